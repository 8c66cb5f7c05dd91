"""What a click in the 3D view picks, and the panel that shows it: pure functions of the scene
layout and the run summary (no viser; tested without a server).

A click on a mesh picks the contacts that mesh carries (a hula finger its finger contact, a
stop's bracket or block the faces of that stop, the fuel nozzle its collar contacts, a
floating seal its seal contacts); a mesh that carries none picks its body (the liner's
shell, the TP), whose panel lists its mass, principal moments of inertia and contacts.
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass

import numpy as np

from combviz.viewer import results as rs
from combviz.viewer import unitsys as us

# a part named <stem><suffix> carries the contacts named <stem>_...
_PART_SUFFIXES = ("_bracket", "_block")
# parts whose contacts have another stem
_PART_CONTACT_STEMS = {"fuel_nozzle": "collar"}


@dataclass(frozen=True)
class Pick:
    kind: str  # "contacts" | "body"
    name: str  # the part's (contacts) or body's name
    contacts: tuple[str, ...] = ()


def pick_for_part(part_name: str, body: str, contact_names) -> Pick:
    """What a click on the mesh ``part_name`` of ``body`` picks."""
    stem = part_name
    for suf in _PART_SUFFIXES:
        if stem.endswith(suf):
            stem = stem[: -len(suf)]
    stem = _PART_CONTACT_STEMS.get(stem, stem)
    found = tuple(c for c in contact_names if c == stem or c.startswith(stem + "_"))
    if found:
        return Pick("contacts", part_name, found)
    return Pick("body", body)


def body_info(design) -> dict[str, dict]:
    """Per body: mass (kg), principal moments of inertia (kg·m², ascending), COM (m)."""
    out = {}
    for name, b in design.bodies.items():
        moments = np.linalg.eigvalsh(np.asarray(b.inertia_tensor_assembly(), float))
        out[name] = {"mass_kg": float(b.mass_kg), "moments_kg_m2": [float(m) for m in moments],
                     "com_m": [float(x) for x in b.com_m]}
    return out


# the figures of one contact, as the group table shows them: (row key, summary key, factor)
CONTACT_FIGURES = (
    ("load_n", "mean_load_n", 1.0),
    ("v_mm_s", "mean_rubbing_velocity_m_s", 1e3),
    ("lv_w", "mean_lv_w", 1.0),
    ("depth_mm", "wear_depth_mm", 1.0),
    ("limit_mm", "limit_mm", 1.0),
    ("hours_to_limit", "hours_to_limit", 1.0),
)


def contact_row(summary: dict, contact: str) -> dict:
    """One contact's figures keyed like a group-table row (SI display units)."""
    c = (summary.get("contacts") or {}).get(contact) or {}
    row = {"contact": contact, "group": c.get("group"), "junction": c.get("junction"),
           "driver": c.get("driver")}
    for key, skey, factor in CONTACT_FIGURES:
        x = c.get(skey)
        row[key] = None if x is None or not math.isfinite(float(x)) else float(x) * factor
    return row


def _titles(system: str, service_hours) -> list[tuple[str, str]]:
    out = []
    mine = {k for k, *_ in CONTACT_FIGURES}  # a contact has no worst junction of its own
    for key, title, *_ in rs.COLUMNS:
        if key not in mine:
            continue
        if key == "depth_mm" and service_hours:
            title = f"depth at {service_hours:,.0f} service hours (mm)"
        out.append((key, us.table_title(key, title, system)))
    return out


def contacts_html(pick: Pick, summary: dict | None, *, system: str = us.SI) -> str:
    """The panel of a picked mesh's contacts: each contact's L, V, L·V, wear depth and hours
    to limit, in the group table's units and format."""
    head = f"<b>{html.escape(pick.name)}</b>: {len(pick.contacts)} contact" + (
        "s" if len(pick.contacts) != 1 else "")
    if summary is None:
        return _box(head + "<br>(figures after the first run)")
    sh = (summary.get("settings") or {}).get("service_hours")
    titles = _titles(system, sh)
    th = "".join(f"<th style='padding:1px 3px;text-align:right'>{html.escape(t)}</th>"
                 for _, t in titles)
    body = []
    for name in pick.contacts:
        r = contact_row(summary, name)
        closed = r["load_n"] is not None and r["load_n"] > 0
        cells = "".join(
            f"<td style='padding:1px 3px;text-align:right' data-col='{k}'>"
            f"{html.escape(us.table_cell(r[k], k, system, rs.fmt))}</td>" for k, _ in titles)
        note = "" if closed else " <i>(open: never closes)</i>"
        body.append(f"<tr data-contact='{html.escape(name)}'><td style='padding:1px 3px'>"
                    f"{html.escape(name)}{note}<br><span style='color:#777'>group "
                    f"{html.escape(str(r['group']))}</span></td>{cells}</tr>")
    table = ("<table id='combviz-pick-contacts' style='border-collapse:collapse;font-size:11px;"
             f"width:100%'><thead><tr><th style='text-align:left'>contact</th>{th}</tr></thead>"
             f"<tbody>{''.join(body)}</tbody></table>")
    return _box(head + table)


def body_html(pick: Pick, info: dict | None, summary: dict | None, *,
              system: str = us.SI) -> str:
    """The panel of a picked body: mass, principal moments of inertia, its contacts with their
    mean loads."""
    name = pick.name
    if name == "ground" or info is None or name not in info:
        return _box(f"<b>{html.escape(name)}</b>: fixed parts (ground)")
    b = info[name]
    moments = ", ".join(us.inertia(m, system) for m in b["moments_kg_m2"])
    rows = []
    for c, row in ((summary or {}).get("contacts") or {}).items():
        if name in (row.get("body_a"), row.get("body_b")):
            ld = row.get("mean_load_n")
            rows.append((ld or 0.0, c, row.get("group")))
    rows.sort(reverse=True)
    lines = "".join(
        f"<tr data-contact='{html.escape(c)}'><td>{html.escape(c)}</td>"
        f"<td style='color:#777'>{html.escape(str(g))}</td>"
        f"<td style='text-align:right'>{html.escape(us.force(ld, system))}</td></tr>"
        for ld, c, g in rows)
    return _box(f"<b id='combviz-pick-body' data-body='{html.escape(name)}'>{html.escape(name)}"
                f"</b><br>mass <span data-col='mass'>{us.mass(b['mass_kg'], system)}</span>; "
                f"principal moments of inertia {moments}<br>{len(rows)} contacts (mean load over "
                "the steady window):<table style='font-size:11px;width:100%'>"
                f"{lines}</table>")


def _box(inner: str) -> str:
    return f"<div id='combviz-pick' style='font-size:11px'>{inner}</div>"


__all__ = ["Pick", "body_html", "body_info", "contact_row", "contacts_html", "pick_for_part"]
