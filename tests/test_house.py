"""The repository's own rules, checked like code (issue 29): small media, no reference to the development
machine's private folders outside the tests and the data notes, no function over 80 lines. The layering contract
is checked by `lint-imports` (pyproject.toml), which the README's test command runs."""

from __future__ import annotations

import ast
import subprocess

from nap_newton.paths import REPO_ROOT

PRIVATE = "../" + "shared"  # spelled apart, so this file does not count itself


def _tracked() -> list[str]:
    out = subprocess.run(["git", "ls-files"], cwd=REPO_ROOT, capture_output=True, text=True, check=True).stdout
    return [f for f in out.splitlines() if (REPO_ROOT / f).is_file()]


def test_every_gif_in_docs_media_is_under_2_mb():
    sizes = {p.name: p.stat().st_size for p in (REPO_ROOT / "docs" / "media").glob("*.gif")}
    assert sizes and {k: v for k, v in sizes.items() if v >= 2_000_000} == {}


def test_no_private_folder_outside_tests_and_the_data_notes():
    """A user of the published repository has no ../shared: code and docs cite docs/ instead. The evaluation
    records in docs/results/ keep the clip source paths they were made from (data, not instructions)."""
    allowed = ("tests/", "docs/data.md", "docs/results/")
    hits = []
    for f in _tracked():
        if f.startswith(allowed) or f.endswith((".gif", ".png", ".pt", ".npz")):
            continue
        text = (REPO_ROOT / f).read_text(errors="ignore")
        hits += [f"{f}:{i}" for i, line in enumerate(text.splitlines(), 1) if PRIVATE in line]
    assert hits == []


def test_no_function_over_80_lines_outside_tests():
    long = []
    for f in _tracked():
        if not f.endswith(".py") or f.startswith("tests/"):
            continue
        for node in ast.walk(ast.parse((REPO_ROOT / f).read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = node.end_lineno - node.lineno + 1
                if n > 80:
                    long.append(f"{f}:{node.lineno} {node.name} ({n} lines)")
    assert long == []


def test_every_planted_bug_still_finds_its_code():
    """scripts/mutation_check.py plants each bug by replacing a snippet that must stand exactly once in its file;
    a change that rewrites the code leaves the plant stale (found only when the half-hour mutation run comes). CI
    names such a plant at once, so it is mended with the change that moved its code."""
    import importlib.util
    import sys

    spec = importlib.util.spec_from_file_location("mutation_check", REPO_ROOT / "scripts" / "mutation_check.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("mutation_check", module)  # dataclasses look their module up there
    spec.loader.exec_module(module)
    stale = [f"{m.name} ({m.file}: found {(REPO_ROOT / m.file).read_text().count(m.old)} times)"
             for m in module.MUTATIONS if (REPO_ROOT / m.file).read_text().count(m.old) != 1]  # fmt: skip
    assert len(module.MUTATIONS) > 100 and stale == []


def test_the_documented_task_inputs_are_the_tasks_own():
    """docs/state_layouts.md's table of the NaP tasks' inputs says what each task's ``obs_words`` says (the words
    controller.json carries): the same widths, part by part, and 358 more in the total."""
    import re

    from nap_newton.envs.registry import get_task

    text = (REPO_ROOT / "docs/state_layouts.md").read_text()
    rows = re.findall(r"^\| `(\w+)` \| ([^|]+) \| (\d+) \|$", text, flags=re.M)
    assert [r[0] for r in rows] == ["goal", "reach", "velocity", "sit"]
    for name, parts, total in rows:
        words, width = get_task(name).task_cls.obs_words
        documented = [int(n) for n in re.findall(r"\((\d+)\)", parts)]
        assert sum(documented) == width and int(total) == 358 + width, name
        assert [int(n) for n in re.findall(r"\((\d+)\)", words)] == documented, name
