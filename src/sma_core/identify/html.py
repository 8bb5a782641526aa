"""The report as one HTML page, read top to bottom: how good, where it fails, what is missing, the ladder.

Self-contained: the PNGs are embedded (base64 data URIs) as well as written
beside the page, so the page can be mailed or archived alone. Only the
standard library's ``html.escape`` is used.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path

CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:1100px;margin:2em auto;
padding:0 1em;color:#222;line-height:1.45}
h1{font-size:1.6em;margin-bottom:.2em} h2{margin-top:1.8em;border-bottom:1px solid #ccc;padding-bottom:.2em}
table{border-collapse:collapse;margin:.6em 0;font-size:.92em} td,th{border:1px solid #ddd;padding:.25em .6em;
text-align:right} th{background:#f4f4f4} td.l,th.l{text-align:left}
.verdict{font-size:1.15em;padding:.8em 1em;border-radius:6px;background:#eef6ee;border:1px solid #9c9}
.verdict.none{background:#f3f3f3;border-color:#bbb} .verdict.gap{background:#fff6e6;border-color:#e0a040}
pre{background:#f7f7f7;padding:.6em;overflow-x:auto;font-size:.85em} .warn{color:#a60} .bad{color:#b00} .good{color:#070}
img{max-width:100%;border:1px solid #eee;margin:.5em 0} .small{font-size:.88em;color:#555}
"""


def _e(x) -> str:
    return html.escape(str(x))


def _num(v, fmt="{:.2f}") -> str:
    return "&ndash;" if v is None else fmt.format(v)


def _img(directory: Path, name: str, alt: str) -> str:
    path = directory / name
    if not path.exists():
        return ""
    data = base64.b64encode(path.read_bytes()).decode()
    return f'<img alt="{_e(alt)}" src="data:image/png;base64,{data}">'


def _fit_table(rows: list[tuple[str, dict]]) -> str:
    chans = [c for c in rows[0][1] if any(r[1].get(c) is not None for r in rows)]
    head = "".join(f"<th>{_e(c)}</th>" for c in chans)
    body = "".join("<tr><td class=l>" + _e(name) + "</td>"
                   + "".join(f"<td>{_num(f.get(c))}</td>" for c in chans) + "</tr>"
                   for name, f in rows)
    return f"<table><tr><th class=l>model</th>{head}</tr>{body}</table>"


def _parameters(unc: dict, warnings) -> list[str]:
    out = ["<table><tr><th class=l>parameter</th><th>value</th><th>std</th><th class=l>unit</th>"
           "<th class=l>identifiable</th></tr>"]
    for n, u in unc.items():
        ok = u.get("identifiable")
        out.append(f"<tr><td class=l>{_e(n)}</td><td>{_num(u.get('value'), '{:.5g}')}</td>"
                   f"<td>{_num(u.get('std'), '{:.2g}')}</td><td class=l>{_e(u.get('unit'))}</td>"
                   f"<td class=l>{'<span class=good>yes</span>' if ok else '<span class=warn>no</span>'}"
                   "</td></tr>")
    out.append("</table>")
    out += [f"<p class=warn>&#9888; {_e(w)}</p>" for w in warnings or []]
    return out


def _rig_constants(rows: list[dict]) -> list[str]:
    """The rig constants fitted with their tolerances as priors: file, fit, verdict."""
    if not rows:
        return []
    out = ["<h3>Rig constants (as the final model fits them; each known to a tolerance, fitted with it "
           "as a prior)</h3>",
           "<table><tr><th class=l>constant</th><th>rig file</th><th>tolerance</th><th>fitted</th>"
           "<th>std</th><th class=l>unit</th><th class=l>finding</th></tr>"]
    for r in rows:
        finding = ("<span class=warn>off: outside its tolerance; measure it again</span>"
                   if r.get("off") else
                   "at the edge: outside its tolerance by less than its uncertainty"
                   if r.get("edge") else "<span class=good>within its tolerance</span>")
        out.append(f"<tr><td class=l>{_e(r['name'])}</td><td>{_num(r.get('rig_file'), '{:.5g}')}</td>"
                   f"<td>{_num(r.get('tolerance'), '{:.2g}')}</td>"
                   f"<td>{_num(r.get('fitted'), '{:.5g}')}</td><td>{_num(r.get('std'), '{:.2g}')}</td>"
                   f"<td class=l>{_e(r.get('unit'))}</td><td class=l>{finding}</td></tr>")
    out.append("</table>")
    return out


def _candidates(cands: list[dict]) -> list[str]:
    out = ["<table><tr><th>rank</th><th class=l>effect</th><th>delta BIC</th>"
           "<th>mean fit gain</th><th class=l>signature</th><th class=l>evidence</th></tr>"]
    for c in cands:
        gains = [g for g in c["fit_gain"].values() if g is not None]
        mg = sum(gains) / len(gains) if gains else None
        out.append(f"<tr><td>{c['rank']}</td><td class=l>{_e(c['effect'])}</td>"
                   f"<td>{_num(c['delta_bic'], '{:+.1f}')}</td><td>{_num(mg, '{:+.2f} %')}</td>"
                   f"<td class=l>{'present' if c['signature_present'] else 'absent'}</td>"
                   f"<td class='l small'>{_e(c['evidence'])}</td></tr>")
    out.append("</table>")
    return out


def _discovery(d: dict | None) -> list[str]:
    if not d:
        return []
    out = [f"<h2>5. Beyond the catalogue: the missing term at the {_e(d['link'])} link</h2>",
           f"<p>Library terms of the failing link, tested on {_e(d.get('test', ''))}, "
           "selected by sparse regression (STLSQ) and confirmed by a free-run refit of the whole "
           f"model. {_e(d['reason'])}.</p>"]
    if d.get("terms"):
        out.append("<table><tr><th class=l>term</th><th>coefficient</th><th>std</th>"
                   "<th class=l>unit</th><th class=l>known physical form</th></tr>")
        for t in d["terms"]:
            out.append(f"<tr><td class=l>{_e(t['term'])}</td>"
                       f"<td>{_num(t['coefficient'], '{:.5g}')}</td>"
                       f"<td>{_num(t.get('std'), '{:.2g}')}</td><td class=l>{_e(t['unit'])}</td>"
                       f"<td class=l>{_e(t.get('known_as') or 'none in the library')}</td></tr>")
        out.append("</table>")
    if d.get("fit_percent"):
        out.append(_fit_table([("best catalogue model", d["baseline_fit_percent"]),
                               ("+ discovered term" + ("" if d["survived"] else " (rejected)"),
                                d["fit_percent"])]))
        out.append(f"<p>delta BIC of the term: {_num(d.get('delta_bic'), '{:+.1f}')}.</p>")
    if d.get("effect_file"):
        out.append(f"<p>Written as an effect in the catalogue's contract: "
                   f"<code>{_e(d['effect_file'])}</code>; add it with "
                   f"<code>--effects {_e(d['effect_spec'])}</code> and the ladder goes on.</p>")
    rows = sorted((r for r in d.get("library", []) if r.get("alone_explained") is not None),
                  key=lambda r: -r["alone_explained"])[:8]
    if rows:
        out.append("<p class=small>Library terms by the share of the link's residual each "
                   "explains alone (after the baseline's own parameters):</p><table>"
                   "<tr><th class=l>term</th><th>explained alone</th></tr>")
        out += [f"<tr><td class=l>{_e(r['form'])}</td><td>{_num(r['alone_explained'], '{:.1%}')}"
                "</td></tr>" for r in rows]
        out.append("</table>")
    return out


def _experiment(x: dict | None) -> list[str]:
    if not x:
        return []
    out = ["<h2>6. The next experiment</h2>", f"<p><b>Why:</b> {_e(x['why'])}.</p>"]
    if x["kind"] == "between":
        out.append(f"<p>The designed profile's predicted separation of "
                   f"{_e(' and '.join(x['between']))}: delta BIC "
                   f"{_num(x['predicted_separation'], '{:.1f}')} (this record's own input: "
                   f"{_num(x['first_record_separation'], '{:.1f}')}; a verdict needs "
                   f"{_num(x['threshold'], '{:g}')}).</p>")
    else:
        out.append(f"<p>Predicted relative standard deviation of {_e(x['parameter'])} from the "
                   f"designed record: {_num(x['predicted_relative_std'], '{:.3g}')} (this "
                   f"record's input: {_num(x['first_record_relative_std'], '{:.3g}')}); "
                   + ("it would be identifiable." if x["identifiable"] else
                      "<span class=warn>no profile within the limits found makes it "
                      "identifiable: treat it as assumed</span>.") + "</p>")
    lim = x.get("limits", {})
    out.append(f"<p>Profile <code>{_e(x['profile_file'])}</code> ({_e(x['profile_format'])}), "
               f"{_num(x['duration'], '{:g}')} s, |u| &le; {_num(lim.get('u_max'), '{:g}')}, "
               f"predicted peak wire temperature "
               f"{_num(x['predicted_peak_temperature'], '{:.1f}')} &deg;C (limit "
               f"{_num(lim.get('temperature_limit'), '{:g}')} &deg;C less "
               f"{_num(lim.get('margin'), '{:g}')}). Play it: <code>{_e(x['play'])}</code>.</p>")
    return out


def render_html(report: dict, directory: Path) -> str:
    """The page for ``report`` (a report dict), figures read from ``directory``."""
    v = report.get("verdict", {})
    missing = v.get("missing_effect")
    base = report["baseline"]
    out = [f"<!doctype html><html><head><meta charset=utf-8><title>SMA identification: "
           f"{_e(report['record'])}</title><style>{CSS}</style></head><body>"]
    out.append(f"<h1>Identification report</h1><p class=small>record: <b>{_e(report['record'])}</b>"
               f" &middot; channels fitted: {_e(', '.join(report.get('channels', [])))}"
               f" &middot; {_e(report['segments']['text'])}</p>")
    if v.get("not_in_catalogue"):
        out.append(f"<div class='verdict gap'>Not in the catalogue: the error left in "
                   f"<b>{_e(v.get('where') or v.get('link'))}</b> is explained by no candidate"
                   + (f" (first verdict: {_e(missing)}, confidence {_e(v.get('confidence'))})"
                      if missing else "")
                   + f".<br><span class=small>{_e(v.get('not_in_catalogue_reason', ''))}</span>"
                   "</div>")
    elif missing:
        out.append(f"<div class=verdict>Missing effect: <b>{_e(missing)}</b> "
                   f"(confidence {_e(v.get('confidence'))}).<br><span class=small>"
                   f"{_e(v.get('reason', ''))}</span></div>")
    else:
        out.append(f"<div class='verdict none'>No missing effect: no candidate is worth its "
                   f"parameters.<br><span class=small>{_e(v.get('reason', ''))}</span></div>")

    out.append("<h2>1. How good the model is</h2>")
    rows = [("baseline" + (f" ({', '.join(base['effects'])})" if base["effects"] else ""),
             base["fit_percent"])]
    ladder = report.get("ladder", [])
    for step in ladder[1:]:
        rows.append((f"+ {step['added']}", step["fit_percent"]))
    out.append("<p>Fit % on the held-out segment, 100 (1 &minus; ||y &minus; &ycirc;|| / "
               "||y &minus; mean y||), free-run simulation from the record's inputs and initial "
               "state:</p>" + _fit_table(rows))
    out.append(_img(directory, "compare.png", "measurement and model"))
    out.append(_img(directory, "wire_compare.png", "measured and predicted strain"))
    phys = report.get("physical_values", {}).get("stress_rate_MPa_per_degC")
    if phys:
        out.append(f"<p><b>Fitted physical value:</b> {_e(phys['text'])}.</p>")
    for name in report.get("figures", []):
        if name.startswith("compare_"):
            out.append(_img(directory, name, "measurement and model, further segment"))
    out.append("<h3>Fitted parameters</h3>")
    out += _parameters(base.get("uncertainty", {}), base.get("warnings", []))
    out += _rig_constants(report.get("rig_constants", []))

    if report.get("candidates"):
        out.append("<h2>2. Where it fails</h2><ul>")
        out += [f"<li>{_e(s)}</li>" for s in report.get("summary", [])]
        out.append("</ul>")
        links = report.get("links", [])
        if links:
            out.append("<table><tr><th class=l>link</th><th class=l>test</th><th>fit %</th>"
                       "<th>error beyond noise</th></tr>")
            for lk in links:
                fits = ", ".join(f"{c} {_num(x)}" for c, x in lk["fit_percent"].items())
                out.append(f"<tr><td class=l>{_e(lk['link'])}</td><td class=l>{_e(lk['test'])}</td>"
                           f"<td>{_e(fits)}</td><td>{_num(lk['excess_error'], '{:.2%}')}</td></tr>")
            out.append("</table>")
            out.append(_img(directory, "links.png", "link tests"))
        out.append("<p>The held-out error split by operating regime (the regimes where the error "
                   "gathers first):</p><table><tr><th class=l>regime</th><th class=l>channel</th>"
                   "<th>share of error</th><th>share of time</th><th>fit % there</th></tr>")
        for r in report["where_it_fails"][:12]:
            out.append(f"<tr><td class=l>{_e(r['region'])}</td><td class=l>{_e(r['channel'])}</td>"
                       f"<td>{_num(r['share_of_error'], '{:.0%}')}</td>"
                       f"<td>{_num(r['share_of_time'], '{:.0%}')}</td>"
                       f"<td>{_num(r['fit_percent'])}</td></tr>")
        out.append("</table>")
        out.append(_img(directory, "regimes.png", "error by regime"))
        out.append(_img(directory, "residuals.png", "residual tests"))

        out.append("<h2>3. What is missing</h2><p>Every candidate effect refitted with the "
                   "baseline; delta BIC on the held-out segment with effective sample counts "
                   f"({_e(report.get('bic_method', {}).get('formula', ''))}); below "
                   f"{_e(report.get('bic_method', {}).get('verdict_threshold'))} an effect is "
                   "worth its parameters.</p>")
        if report.get("excluded_candidates"):
            out.append(f"<p>Withheld from the candidates (<code>--exclude</code>): "
                       f"{_e(', '.join(report['excluded_candidates']))}.</p>")
        out += _candidates(report["candidates"])
        out.append(_img(directory, "candidates.png", "candidates"))

    out.append("<h2>4. The ladder: add it and watch the error fall</h2>")
    if ladder:
        out.append("<table><tr><th>step</th><th class=l>model</th><th>BIC</th><th>delta BIC</th>"
                   "<th class=l>verdict after this step</th></tr>")
        for s in ladder:
            vv = s.get("verdict") or {}
            out.append(f"<tr><td>{s['step']}</td><td class=l>{_e(', '.join(s['effects']) or 'baseline')}"
                       f"</td><td>{_num(s['bic'], '{:.1f}')}</td>"
                       f"<td>{_num(s.get('delta_bic'), '{:+.1f}')}</td>"
                       f"<td class=l>{_e(vv.get('missing_effect') or 'nothing missing')}</td></tr>")
        out.append("</table>")
    out.append(_img(directory, "ladder.png", "ladder"))
    for s in ladder[1:]:
        out.append(f"<h3>Step {s['step']}: + {_e(s['added'])}</h3>")
        out.append("<p>The extended model's fitted parameters:</p>")
        out += _parameters(s.get("uncertainty", {}), s.get("warnings", []))
        vv = s.get("verdict") or {}
        if vv:
            out.append(f"<p><b>Diagnosis of this model:</b> "
                       f"{_e(vv.get('missing_effect') or 'no missing effect')}"
                       + (f" (confidence {_e(vv.get('confidence'))})" if vv.get("missing_effect")
                          else "") + f". <span class=small>{_e(vv.get('reason', ''))}</span></p>")
        if s.get("summary"):
            out.append("<ul>" + "".join(f"<li>{_e(x)}</li>" for x in s["summary"]) + "</ul>")
        if s.get("candidates"):
            out += _candidates(s["candidates"])
    gap = report.get("where_the_error_lives")
    if gap and gap.get("not_in_catalogue"):
        out.append("<h2>5. Beyond the catalogue: where the error lives</h2>"
                   f"<p>{_e(gap['reason'])}.</p><table><tr><th class=l>file</th>"
                   "<th>fit % of the law fitted to this file alone</th></tr>"
                   + "".join(f"<tr><td class=l>{_e(k)}</td><td>{_num(x)}</td></tr>"
                             for k, x in gap["per_file_ceiling"].items()) + "</table>")
    out += _discovery(report.get("discovery"))
    out += _experiment(report.get("experiment"))
    out.append(f"<p class=small>Report version {report.get('report_version')}; "
               f"{_num(report.get('seconds'), '{:.0f}')} s. Method: docs/identification.md.</p>")
    out.append("</body></html>")
    return "\n".join(x for x in out if x)


__all__ = ["render_html"]
