"""Texts the reports share: what a calibration ensemble's members say about the direction of a
change (the comparison's table and the ensemble's printed summary)."""

from __future__ import annotations


def sign_note(p: dict, n: int, more: str, less: str) -> str | None:
    """'sign depends on the calibration: 2 of 3 members higher load, 1 of 3 lower load' when
    members disagree on the direction of a change (each significantly), else None."""
    up, down, same = p["members_up"], p["members_down"], p.get("members_same", 0)
    if up and down:
        return (f"sign depends on the calibration: {up} of {n} members {more}, "
                f"{down} of {n} {less}" + (f", {same} of {n} no significant change"
                                           if same else ""))
    return None


def direction_text(p: dict, n: int, more: str, less: str) -> str:
    """What the members say about the direction of a change: the sign note when they disagree,
    else e.g. '3 of 3 members lower load' or 'no significant change in any member'."""
    note = sign_note(p, n, more, less)
    if note:
        return note
    up, down, same = p["members_up"], p["members_down"], p.get("members_same", 0)
    if not (up or down or same):
        return "-"
    if not (up or down):
        return f"no significant change in any of {same} members"
    k, word = (up, more) if up else (down, less)
    return f"{k} of {n} members {word}" + (f", {same} no significant change" if same else "")
