"""Action-transform layers between the policy and the frame step (see envs/chunked.py for the interface)."""
