"""What the commands print the same way: an error's text on one line, a benchmark's figures."""

from __future__ import annotations

import json


def print_result(result: dict, *, as_json: bool) -> int:
    """A benchmark's figures: one JSON line, or one aligned line per figure."""
    if as_json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:>24}: {v}")
    return 0


def one_line(text: object) -> str:
    """``text`` with its whitespace runs (newlines too) as single spaces."""
    return " ".join(str(text).split())
