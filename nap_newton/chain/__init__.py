"""The stage runner of the trained chain (rsl_configs/chain.yaml, docs/chain.md)."""
