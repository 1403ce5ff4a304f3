"""Reports of check-gains: terminal table, JSON (stable keys, docs/check-gains.md), Markdown.

The figure table and the curves follow a :class:`~auvsym.verify.registry.Registry` (default
:data:`~auvsym.verify.registry.DEFAULT_REGISTRY`; pass ``CheckResult.registry``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator

from auvsym.verify.registry import DEFAULT_REGISTRY, BoundSpec, Registry
from auvsym.verify.sampled import outside_line as sampled_outside_line

__all__ = ["terminal", "markdown", "write_json"]


def _ratio(b, e) -> str:
    """bound / estimate, or '-' when either is not a positive finite number."""
    if isinstance(b, (int, float)) and isinstance(e, (int, float)) and e > 0 and \
            math.isfinite(b):
        return _g(b / e)
    return "-"


def _g(x) -> str:
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    if not math.isfinite(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.4g}"


def _entries(d: dict, specs: tuple[BoundSpec, ...]) -> Iterator[tuple[BoundSpec, dict]]:
    """(spec, its JSON entry) for the specs the result has, in registry order."""
    b = d["bounds"]
    for spec in specs:
        if spec.key in b:
            yield spec, b[spec.key]


def _fig_rows(d: dict, registry: Registry):
    for spec, f in _entries(d, registry.figures()):
        gap = f"x{_g(f['gap'])}" if f["gap"] not in (None,) else ""
        yield (spec.report_label, _g(f["value"]), f["method"], f.get("t_domain") or "?",
               _g(f["estimate"]), _g(f["bound"]), gap, f["dominant"] or f["note"])


def _cond_rows(d: dict):
    for c in d["conditions"]:
        state = ("holds" if c["holds"] else "FAILS") + ("" if c["certain"] else " (not certain)")
        yield (c["id"], _g(c["lhs"]), _g(c["rhs"]), _g(c["margin"]), state, c["text"])


_REGION_HEADER = ("test", "quantity", "value", "lambda_U1 R^2", "margin", "k_s needed",
                  "state", "s_req")


def _region_rows(d: dict):
    """The two region tests of (35d) in their own terms: V(y(0), 0) (decided on) and the
    paper's U2(y(0)) against lambda_U1 R^2 (an older JSON without them gives no rows)."""
    for c in d["conditions"]:
        r = c.get("region")
        if not r:
            continue
        state = ("holds" if c["holds"] else "FAILS") + ("" if c["certain"] else
                                                        " (not certain)")
        state += "" if c.get("decides", True) else " [reported]"
        yield (c["id"], r["quantity"], _g(r["value"]), _g(r["lambda_U1_R2"]), _g(r["margin"]),
               _g(r["k_s_needed"]), state, _g(r["s_required"]))


def _region_intro(d: dict) -> str:
    ch = d["choices"]
    return (f"(35d) region tests: R = rho^-1(2 sqrt(lambda1 k_s)) = "
            f"{_g(ch['region_of_attraction_radius'])}, lambda_U1 = min(1, m_low)/2 = "
            f"{_g(ch.get('lambda_U1'))}; the verdict uses V(y(0), 0) < lambda_U1 R^2 (35d_V0, "
            f"the sublevel set of V), the paper's U2(y(0)) < lambda_U1 R^2 (35d_set_S) is "
            f"reported beside it")


def _table(rows, header) -> str:
    rows = [tuple(str(x) for x in r) for r in rows]
    w = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h)
         for i, h in enumerate(header)]
    w[-1] = len(header[-1])  # the last column is free text
    fmt = "  ".join(f"{{:<{n}}}" for n in w[:-1]) + "  {}"
    out = [fmt.format(*header), fmt.format(*("-" * n for n in w))]
    out += [fmt.format(*r) for r in rows]
    return "\n".join(out)


def _verdict_line(d: dict) -> str:
    v = "HOLD" if d["verdict"] == "holds" else "FAIL"
    how = "certain" if d["certain"] else "NOT certain: rests on estimates (lower bounds of sups)"
    return f"verdict: Theorem 2's sufficient conditions {v} ({how}; decided on {d['decided_on']} " \
           f"norms)"


def _actuation_lines(a: dict) -> tuple[str, list[tuple], list[str]]:
    """(heading, per-axis rows, closing lines) of the actuator-feasibility section."""
    head = ("Actuator feasibility (beside the conditions, not one of them: a necessary "
            "condition on the thrusters)")
    if not a.get("has_thrusters"):
        return head, [], [f"  {a['message']}"]
    att = a["attainable"]
    rows = [(ax, f"[{_g(lo)}, {_g(hi)}]", f"[{_g(nlo)}, {_g(nhi)}]", _g(sup), _g(m),
             _g(r), unit)
            for ax, lo, hi, nlo, nhi, sup, m, r, unit in zip(
                a["axes"], att["min"], att["max"], a["needed_min"], a["needed_max"],
                a["needed_sup"], a["margin"], a["margin_ratio"], a["units"], strict=True)]
    c = a["counts"]
    lines = [f"  needed: {a['needed_method']}; attainable: {att['method']}",
             f"  as whole vectors: {c['sampled']} sampled wrenches, "
             f"{c['screened_by_minimum_norm']} within the limits by the minimum-norm "
             f"allocation, {c['qp_solved']} solved by the box-constrained QP: "
             f"attainable {'yes' if a['attainable_as_vectors'] else 'NO'}, worst residual "
             f"{_g(a['worst_residual'])}, largest thruster utilisation "
             f"{_g(a['max_utilisation'])}",
             f"  actuation: {a['message']}",
             f"  note: {a['note']}"]
    return head, rows, lines


def _sampled_lines(d: dict) -> tuple[str, list[str]]:
    """(heading, lines) of the sampled-loop section (:mod:`auvsym.verify.sampled`)."""
    sc = d["sampled"]
    head = (f"Sampled controller at {_g(sc['rate'])} Hz (simulation.mode: {sc['mode']}; "
            f"beside the conditions, not one of them: a NECESSARY condition from the "
            f"linearised r dynamics, not a certificate of the sampled loop)")
    state = "holds" if sc["holds"] else "FAILS"
    lines = [f"fast mode lambda_max dt = {_g(sc['fast_mode'])} against the limit "
             f"4 / (2 - alpha dt) = {_g(sc['limit'])} (dt = {_g(sc['dt'])} s): {state}, margin "
             f"{_g(sc['margin'])}; it holds at rates above {_g(sc['rate_needed'])} Hz"]
    if not sc["holds"]:
        if d["verdict"] == "holds" and d["certain"]:
            lines.append(sampled_outside_line(sc))
        else:
            lines.append(f"at {_g(sc['rate'])} Hz the sampled loop diverges near the trajectory "
                         f"(and Theorem 2 does not certify the continuous one either)")
    elif sc["mode"] == "sampled" and d["verdict"] == "holds" and d["certain"]:
        lines.append("the sampled run is still outside the continuous certificate: this "
                     "condition is necessary, not sufficient")
    return head, lines


def _sentence(line: str) -> str:
    line = line.strip()
    return line[:1].upper() + line[1:] + "."


_ACT_HEADER = ("axis", "attainable", "needed (sampled)", "sup|needed|", "margin",
               "margin ratio", "unit")


def terminal(d: dict, registry: Registry | None = None) -> str:
    """The report as plain text for a terminal."""
    registry = DEFAULT_REGISTRY if registry is None else registry
    parts = [f"auvsym check-gains {d['config']}", ""]
    parts.append("Bounds (value = certified bound where there is one, else the estimate; "
                 "estimate <= true sup <= bound, reversed for delta, a lower-bound figure; "
                 "t: the times the value holds for, certain verdicts need t >= 0)")
    parts.append(_table(_fig_rows(d, registry), ("figure", "value", "method", "t", "estimate",
                                                 "bound", "gap", "dominant term / note")))
    tr = d["bounds"]["trajectory"]
    parts.append("")
    parts.append("Trajectory set (sup over the times shown and the parameter boxes; "
                 "value [method, t])")
    parts.append("  " + ", ".join(
        f"sup||{k}|| = {_g(f['value'])} [{f['method']}; {f.get('t_domain') or '?'}]"
        for k, f in {**tr["eta_d"], **tr["gamma_d"]}.items()))
    for tname, items in tr["growing"].items():
        if items:
            parts.append(f"  `{tname}` grows without bound in: " + ", ".join(
                it["component"] + ("" if not it["order"] else f"^({it['order']})")
                for it in items))
    for spec, c in _entries(d, registry.curves()):
        name = spec.report_label
        parts.append("")
        parts.append(f"{name}(s) ({c['method']}; {c.get('t_domain') or '?'}): " + ", ".join(
            f"{name}({_g(s)}) = {_g(v)}" for s, v in zip(c["s"], c["value"], strict=True)))
        if c.get("bound") is not None and c["method"] == "bound":
            parts.append("  estimate (a lower bound) / gap: " + ", ".join(
                f"{_g(e)} / x{_ratio(b, e)}"
                for e, b in zip(c["estimate"], c["bound"], strict=True)))
        if c.get("dominant"):
            parts.append(f"  dominant: {c['dominant']}")
    parts.append("")
    parts.append("Conditions of Theorem 2 (lhs > rhs)")
    parts.append(_table(_cond_rows(d), ("id", "lhs", "rhs", "margin", "state", "condition")))
    for c in d["conditions"]:
        if c["note"]:
            parts.append(f"  {c['id']}: {c['note']}")
    region = list(_region_rows(d))
    if region:
        parts.append("")
        parts.append(_region_intro(d))
        parts.append(_table(region, _REGION_HEADER))
    ch = d["choices"]
    parts.append(f"  choices: k_B = {_g(ch['k_B'])}, beta2 = {_g(ch['beta2'])}, lambda1 = "
                 f"{_g(ch['lambda1'])}, region-of-attraction radius = "
                 f"{_g(ch['region_of_attraction_radius'])}")
    y0 = d["y0"]
    parts.append(f"  y(0): ||z(0)|| = {_g(y0['z0_norm'])}, P(0) = {_g(y0['P0'])} (with the "
                 f"proof's scalar beta1 = min beta), Q(0) <= {_g(y0['Q0_bound'])}, "
                 f"||y(0)|| <= {_g(y0['y0_norm'])}" +
                 ("" if "V0" not in y0 else
                  f", V(y(0), 0) <= {_g(y0['V0'])}, U2(y(0)) <= {_g(y0['U2'])}"))
    if d["per_axis"]:
        parts.append("")
        parts.append("Per-axis (35a) (componentwise norms, Xian et al. 2004)")
        parts.append(_table([(a["axis"], _g(a["beta"]), _g(a["rhs"]),
                              "holds" if a["holds"] else "FAILS", "/".join(a["methods"]))
                             for a in d["per_axis"]],
                            ("axis", "beta_i", "rhs_i", "state", "methods")))
    if d.get("actuation") is not None:
        head, rows, lines = _actuation_lines(d["actuation"])
        parts += ["", head]
        if rows:
            parts.append(_table(rows, _ACT_HEADER))
        parts += lines
    if d.get("sampled") is not None:
        head, lines = _sampled_lines(d)
        parts += ["", head] + [f"  {ln}" for ln in lines]
    s = d["suggested"]
    parts.append("")
    if s.get("held"):
        parts.append(f"Suggested gains: none; {s['note']}")
    else:
        parts.append(f"Suggested gains (same bounds, x{_g(s['margin'])} margin): alpha = "
                     f"{_g(s['alpha'])}, beta = {_g(s['beta'])}, k_s = {_g(s.get('ks'))}"
                     f" (alpha infimum {_g(s['alpha_infimum'])} as k_B -> min k1)")
    if s.get("ks") is None and s.get("ks_note") and not s.get("held"):
        parts.append(f"  k_s: {s['ks_note']}")
    parts.append("")
    parts.append("Assumptions this verdict rests on")
    parts += [f"  - {a}" for a in d["assumptions"]]
    parts += [f"  - {n}" for n in d["notes"]]
    parts.append("")
    parts.append(_verdict_line(d))
    parts.append("These are sufficient conditions: failing them does not mean the loop is "
                 "unstable (see docs/check-gains.md).")
    return "\n".join(parts)


def _md_table(header, rows) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(x).replace("|", "\\|") for x in r) + " |" for r in rows]
    return "\n".join(out)


def markdown(d: dict, registry: Registry | None = None) -> str:
    """The report as Markdown."""
    registry = DEFAULT_REGISTRY if registry is None else registry
    parts = [f"# check-gains report: `{d['config']}`", "", f"**{_verdict_line(d)}**", ""]
    parts.append("## Bounds")
    parts.append("")
    parts.append("`value` is the certified bound where there is one, else the estimate "
                 "(largest value found: a lower bound of the true sup; for delta, a lower-bound "
                 "figure, the other way round). `t`: the times the value holds for; a `certain` "
                 "verdict rests only on figures for every t >= 0.")
    parts.append("")
    parts.append(_md_table(("figure", "value", "method", "t", "estimate", "bound", "gap",
                            "dominant term / note"), list(_fig_rows(d, registry))))
    for spec, c in _entries(d, registry.curves()):
        name = spec.report_label
        parts += ["", f"{name}(s), {c['method']}, t {c.get('t_domain') or '?'}:", ""]
        bnd = c.get("bound") or [None] * len(c["s"])
        parts.append(_md_table(("s", f"{name}(s)", "estimate", "bound"),
                               [(_g(s), _g(v), _g(e), "-" if b is None else _g(b))
                                for s, v, e, b in zip(c["s"], c["value"], c["estimate"], bnd,
                                                      strict=True)]))
    parts += ["", "## Conditions", ""]
    parts.append(_md_table(("id", "lhs", "rhs", "margin", "state", "condition", "note"),
                           [(*r, c["note"]) for r, c in zip(_cond_rows(d), d["conditions"],
                                                            strict=True)]))
    region = list(_region_rows(d))
    if region:
        parts += ["", _region_intro(d) + ":", ""]
        parts.append(_md_table(_REGION_HEADER, region))
    ch = d["choices"]
    parts += ["", f"k_B = {_g(ch['k_B'])}, beta2 = {_g(ch['beta2'])}, lambda1 = "
              f"{_g(ch['lambda1'])}, region-of-attraction radius "
              f"{_g(ch['region_of_attraction_radius'])}, required {_g(ch['s_required'])}" +
              ("" if "s_required_set_S" not in ch else
               f" (V(0) test; the set-S test requires {_g(ch['s_required_set_S'])})") + "."]
    if d["per_axis"]:
        parts += ["", "## Per-axis (35a)", ""]
        parts.append(_md_table(("axis", "beta_i", "rhs_i", "state"),
                               [(a["axis"], _g(a["beta"]), _g(a["rhs"]),
                                 "holds" if a["holds"] else "FAILS") for a in d["per_axis"]]))
    if d.get("actuation") is not None:
        a = d["actuation"]
        _, rows, lines = _actuation_lines(a)
        parts += ["", "## Actuator feasibility", "",
                  "Beside the conditions, not one of them: a necessary condition on the "
                  "thrusters.", ""]
        if rows:
            parts += [_md_table([h.replace("|", "\\|") for h in _ACT_HEADER], rows), ""]
            parts += [_sentence(lines[0]), "", _sentence(lines[1]), "",
                      f"**{a['message']}**", "", f"Note: {a['note']}."]
        else:
            parts.append(a["message"] + ".")
    if d.get("sampled") is not None:
        head, lines = _sampled_lines(d)
        parts += ["", "## Sampled controller", "", head + ".", ""]
        parts.append(_sentence(lines[0]))
        for ln in lines[1:]:
            parts += ["", f"**{ln}.**"]
    s = d["suggested"]
    parts += ["", "## Suggested gains", "",
              f"None: {s['note']}." if s.get("held") else
              f"alpha = {_g(s['alpha'])}, beta = {_g(s['beta'])}, k_s = {_g(s.get('ks'))} "
              f"(margin x{_g(s['margin'])}; alpha infimum {_g(s['alpha_infimum'])})."]
    if s.get("ks") is None and s.get("ks_note") and not s.get("held"):
        parts.append(f"k_s: {s['ks_note']}")
    parts += ["", "## Assumptions", ""] + [f"- {a}" for a in d["assumptions"]]
    parts += [f"- {n}" for n in d["notes"]]
    parts += ["", "Settings: " + json.dumps(d["settings"]) + f"; {d['seconds']:.2f} s.", ""]
    return "\n".join(parts)


def write_json(d: dict, path) -> None:
    with open(path, "w") as fh:
        json.dump(d, fh, indent=2, allow_nan=False, default=_default)


def _default(o):
    import numpy as np

    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
