"""A self-contained HTML page about one calibration result.

The page holds the extrinsic(s) with their one-sigma uncertainty per axis (millimetres and
degrees), errors against a ground truth when one is given, laser overlays with the initial
guess and with the result (PNG images embedded as base64, so the file can be mailed or
archived on its own), the method's diagnostics and configuration, and the command that made
it. Nothing is fetched from the network and nothing here writes files: the caller saves the
returned text (``camlidar report`` does, atomically).
"""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Mapping, Sequence
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from camlidar import __version__
from camlidar.data.extrinsic import Extrinsic
from camlidar.data.result import CalibrationResult
from camlidar.data.views import LaserView
from camlidar.errors import InputFormatError
from camlidar.eval.cost_slices import AXES, CostSlices
from camlidar.eval.errors import compare_results
from camlidar.eval.overlay import draw_overlay
from camlidar.geometry import se3

__all__ = ["png_data_uri", "render_report", "translation_rotation_sigma"]

_RAD2DEG = 180.0 / math.pi
# Images wider than this are shrunk before embedding: the page stays a few MB at most.
_MAX_WIDTH = 1280

_CSS = """
body { font-family: sans-serif; margin: 2em; color: #222; max-width: 1400px; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em 0; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: right; }
th { background: #eee; }
td.key, th.key { text-align: left; font-family: monospace; }
pre { background: #f4f4f4; padding: 0.6em; overflow-x: auto; }
figure { display: inline-block; margin: 0 1em 1em 0; vertical-align: top; }
figcaption { font-size: 0.9em; color: #555; }
img { max-width: 100%; border: 1px solid #999; }
svg.slice { margin: 0 0.6em 0.6em 0; }
.note { font-size: 0.9em; color: #555; }
"""


def _esc(value: Any) -> str:
    return html.escape(str(value), quote=True)


def png_data_uri(bgr: NDArray[np.uint8]) -> str:
    """``data:image/png;base64,...`` of a (H, W, 3) BGR uint8 image, shrunk to 1280 px wide."""
    img = np.asarray(bgr)
    if img.shape[1] > _MAX_WIDTH:
        scale = _MAX_WIDTH / img.shape[1]
        img = cv2.resize(img, (_MAX_WIDTH, max(1, round(img.shape[0] * scale))),
                         interpolation=cv2.INTER_AREA)
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise InputFormatError("report: could not encode an overlay as PNG")
    return "data:image/png;base64," + base64.b64encode(buf.tobytes()).decode("ascii")


def _fmt(v: Any) -> str:
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.6g}"
    if isinstance(v, (list, tuple)):
        items = [_fmt(x) for x in v[:12]]
        more = f", ... ({len(v)} values)" if len(v) > 12 else ""
        return "[" + ", ".join(items) + more + "]"
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{k}: {_fmt(x)}" for k, x in list(v.items())[:12]) + "}"
    return str(v)


def _kv_table(title: str, items: Mapping[str, Any]) -> str:
    if not items:
        return f"<h2>{_esc(title)}</h2><p class='note'>none</p>"
    rows = "".join(
        f"<tr><td class='key'>{_esc(k)}</td><td class='key'>{_esc(_fmt(v))}</td></tr>"
        for k, v in items.items()
    )
    return f"<h2>{_esc(title)}</h2><table>{rows}</table>"


def translation_rotation_sigma(
    e: Extrinsic,
) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """One-sigma of the translation (m) and of the rotation about the parent axes (rad).

    With the left perturbation ``T = Exp(xi) T_mean``, the child origin moves by
    ``rho + phi x t`` to first order, so the translation covariance is ``J cov J^T`` with
    ``J = [I, -hat(t)]``; the rotation one-sigma is that of ``phi`` (small rotations about the
    parent frame's x, y, z axes). Unobservable directions are held
    (:meth:`~camlidar.data.extrinsic.Extrinsic.held_covariance`). ``None`` when the
    extrinsic has no covariance.
    """
    held = e.held_covariance()
    return None if held is None else _sigma_of(e, held[0])


def _sigma_of(
    e: Extrinsic, cov: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`translation_rotation_sigma` from ``e``'s held (6, 6) covariance ``cov``."""
    J = np.hstack([np.eye(3), -se3.hat(e.t)])
    cov_t = J @ cov @ J.T
    sig_t = np.sqrt(np.clip(np.diag(cov_t), 0.0, None))
    sig_phi = np.sqrt(np.clip(np.diag(cov)[3:], 0.0, None))
    return sig_t, sig_phi


def _extrinsic_section(e: Extrinsic) -> str:
    x = e.xyz_rpy()
    held_cov = e.held_covariance()  # one eigen-decomposition for the sigmas and the count
    sig = None if held_cov is None else _sigma_of(e, held_cov[0])
    held = 0 if held_cov is None else held_cov[1]
    rows = []
    for k, axis in enumerate("xyz"):
        st = "-" if sig is None else f"{sig[0][k] * 1e3:.3f} mm"
        sr = "-" if sig is None else f"{sig[1][k] * _RAD2DEG:.4f} deg"
        rows.append(f"<tr><td class='key'>{axis}</td><td>{x[k]:+.6f} m</td><td>{st}</td>"
                    f"<td>{sr}</td></tr>")
    rpy = ", ".join(f"{v * _RAD2DEG:+.5f}" for v in x[3:])
    q = e.quaternion_xyzw()
    matrix = "\n".join("  ".join(f"{v:+.9f}" for v in row) for row in e.T)
    return (
        f"<h3>{_esc(e.name)}: {_esc(e.child)} points into the {_esc(e.parent)} frame</h3>"
        "<table><tr><th class='key'>axis</th><th>translation</th><th>1&sigma; translation</th>"
        "<th>1&sigma; rotation about the axis</th></tr>" + "".join(rows) + "</table>"
        f"<p>roll, pitch, yaw = {rpy} deg (R = Rz(yaw) Ry(pitch) Rx(roll), fixed axes)</p>"
        f"<p class='note'>Axes are those of the {_esc(e.parent)} frame. The translation is "
        f"the {_esc(e.child)} origin in that frame; its 1&sigma; and the 1&sigma; of a small "
        "rotation about each axis come from the covariance of the left perturbation "
        "xi = (rho, phi)"
        + (f", with its {held} unobservable direction(s) held where the method held them (the "
           "diagnostics' note names them)" if held else "")
        + ".</p>"
        f"<p>quaternion (x, y, z, w): {_esc(' '.join(f'{v:+.9f}' for v in q))}</p>"
        f"<pre>{_esc(matrix)}</pre>"
    )


def _truth_section(result: CalibrationResult, truth: CalibrationResult) -> str:
    rows = []
    for err in compare_results(result, truth):
        nees = "-" if err.nees is None else f"{err.nees:.2f}"
        rows.append(
            f"<tr><td class='key'>T_{_esc(err.parent)}_{_esc(err.child)}</td>"
            f"<td>{err.rotation_deg:.4f}</td><td>{err.translation_m * 1e3:.2f}</td>"
            f"<td>{nees}</td></tr>"
        )
    return (
        "<h2>Against the ground truth</h2><table><tr><th class='key'>extrinsic</th>"
        "<th>rotation error (deg)</th><th>translation error (mm)</th><th>NEES (6 dof)</th>"
        "</tr>" + "".join(rows) + "</table>"
    )


def _overlay_section(
    views: Sequence[LaserView], result: CalibrationResult, initial: CalibrationResult | None,
) -> str:
    if not views:
        return ("<h2>Overlays</h2><p class='note'>the data holds no images with laser points "
                "to draw</p>")
    parts = ["<h2>Overlays</h2><p class='note'>Laser points projected with the extrinsic, "
             "coloured by range (near red, far blue); edges should line up.</p>"]
    for view in views:
        parts.append("<div>")
        pairs = [("result", result)] if initial is None else [("initial guess", initial),
                                                               ("result", result)]
        for caption, res in pairs:
            T = res.get(view.image.frame, view.sensor_frame).T
            uri = png_data_uri(draw_overlay(view, T))
            label = f"{view.label or 'view'}: {caption}"
            parts.append(f"<figure><img src='{uri}' alt='{_esc(label)}'>"
                         f"<figcaption>{_esc(label)}</figcaption></figure>")
        parts.append("</div>")
    return "".join(parts)


def _svg_slice(offsets: NDArray[np.float64], values: NDArray[np.float64], unit_scale: float,
               unit: str, title: str, best: float) -> str:
    """One slice as an inline SVG line chart (no script, no external resources)."""
    w, h, ml, mr, mt, mb = 300, 170, 52, 10, 22, 30
    ok = np.isfinite(values)
    x = offsets * unit_scale
    lo_x, hi_x = float(x[0]), float(x[-1])
    parts = [f"<svg class='slice' xmlns='http://www.w3.org/2000/svg' width='{w}' "
             f"height='{h}' viewBox='0 0 {w} {h}' role='img' aria-label='{_esc(title)}'>",
             f"<rect x='{ml}' y='{mt}' width='{w - ml - mr}' height='{h - mt - mb}' "
             "fill='#fafafa' stroke='#999'/>",
             f"<text x='{w / 2}' y='14' text-anchor='middle' font-size='12'>{_esc(title)}</text>"]
    if not ok.any():
        parts.append(f"<text x='{w / 2}' y='{h / 2}' text-anchor='middle' font-size='11'>"
                     "no finite value</text></svg>")
        return "".join(parts)
    lo_v, hi_v = float(values[ok].min()), float(values[ok].max())
    span_v = hi_v - lo_v if hi_v > lo_v else 1.0

    def px(xv: float) -> float:
        return ml + (xv - lo_x) / (hi_x - lo_x) * (w - ml - mr)

    def py(v: float) -> float:
        return mt + (1.0 - (v - lo_v) / span_v) * (h - mt - mb)

    # Runs of finite values become separate lines: gaps show where the data ran out.
    run: list[str] = []
    for xv, v, good in zip(x, values, ok, strict=True):
        if good:
            run.append(f"{px(float(xv)):.1f},{py(float(v)):.1f}")
        if (not good or xv == x[-1]) and run:
            parts.append(f"<polyline fill='none' stroke='#1f5fa8' stroke-width='1.6' "
                         f"points='{' '.join(run)}'/>")
            run = []
    parts.append(f"<line x1='{px(0.0):.1f}' y1='{mt}' x2='{px(0.0):.1f}' y2='{h - mb}' "
                 "stroke='#c22' stroke-dasharray='3,2'/>")
    if np.isfinite(best):
        j = int(np.argmin(np.abs(offsets - best)))
        parts.append(f"<circle cx='{px(float(x[j])):.1f}' cy='{py(float(values[j])):.1f}' "
                     "r='3.5' fill='#c22'/>")
    for xv in (lo_x, 0.0, hi_x):
        parts.append(f"<text x='{px(xv):.1f}' y='{h - mb + 13}' text-anchor='middle' "
                     f"font-size='10'>{xv:+.3g}</text>")
    parts.append(f"<text x='{w / 2}' y='{h - 3}' text-anchor='middle' font-size='10'>"
                 f"offset ({unit})</text>")
    for v in (lo_v, hi_v):
        parts.append(f"<text x='{ml - 3}' y='{py(v) + 3:.1f}' text-anchor='end' "
                     f"font-size='9'>{v:.4g}</text>")
    parts.append("</svg>")
    return "".join(parts)


def _clock_section(result: CalibrationResult) -> str:
    """The estimated camera-lidar clock offset and the statistic's profile over it, or ""."""
    clock = result.clock_offset_ms()
    profile = result.diagnostics.get("clock_offset_profile")
    if clock is None or not isinstance(profile, list) or not profile:
        return ""
    offset, sigma = clock
    prof = np.array(sorted((float(a), float(b)) for a, b in profile))
    pm = "" if sigma is None else f" &plusmn; {sigma:.2f}"
    chart = _svg_slice(prof[:, 0] - offset, prof[:, 1], 1.0, "ms from the estimate",
                       "statistic vs clock offset", 0.0)
    return (
        "<h2>Clock offset</h2>"
        f"<p>{offset:+.2f}{pm} ms: an image stamped s by the camera was taken at lidar "
        "time s + offset (option estimate_clock_offset). The chart is the statistic, "
        "maximised over the pose, at each offset tried; the dashed line is the estimate.</p>"
        "<div class='slices'>" + chart + "</div>"
    )


def _slices_section(slices: CostSlices | None, note: str) -> str:
    if slices is None:
        return f"<h2>Cost-function slices</h2><p class='note'>{_esc(note or 'not computed')}</p>"
    obj = slices.objective
    best = slices.best_offsets()
    charts, rows = [], []
    for i, axis in enumerate(AXES):
        scale, unit = (1e3, "mm") if i < 3 else (_RAD2DEG, "deg")
        charts.append(_svg_slice(slices.offsets[i], slices.values[i], scale, unit,
                                 f"{axis} ({unit})", float(best[i])))
        b = "-" if not np.isfinite(best[i]) else f"{best[i] * scale:+.3g} {unit}"
        step = (slices.offsets[i, 1] - slices.offsets[i, 0]) * scale
        rows.append(f"<tr><td class='key'>{axis}</td><td>{b}</td><td>{step:.3g} {unit}</td>"
                    "</tr>")
    at = "".join(f"<tr><td class='key'>{_esc(k)}</td><td>{v:.6g}</td></tr>"
                 for k, v in slices.at.items())
    return (
        "<h2>Cost-function slices</h2>"
        f"<p>{_esc(obj.name)} ({_esc(obj.better)} is better) of T_{_esc(obj.parent)}_"
        f"{_esc(obj.child)}, one axis of the estimate's x, y, z, roll, pitch, yaw changed at a "
        "time; the dashed line is the estimate.</p>"
        f"<p class='note'>{_esc(obj.note)}</p>"
        f"<table><tr><th class='key'>extrinsic</th><th>{_esc(obj.name)}</th></tr>{at}</table>"
        "<div class='slices'>" + "".join(charts) + "</div>"
        "<table><tr><th class='key'>axis</th><th>best value on the slice at</th>"
        "<th>grid step</th></tr>" + "".join(rows) + "</table>"
        "<p class='note'>A best value away from zero by more than a step or two means the "
        "estimate is not at the optimum along that axis; a flat slice means the data hardly "
        "constrain it.</p>"
    )


def render_report(
    result: CalibrationResult,
    views: Sequence[LaserView] = (),
    *,
    command: str = "",
    initial: CalibrationResult | None = None,
    truth: CalibrationResult | None = None,
    data_label: str = "",
    slices: CostSlices | None = None,
    slices_note: str = "",
) -> str:
    """The HTML text of the report (UTF-8, no external resources).

    Args:
        result: the calibration result to show.
        views: images with their laser points (``observations.laser_views()``), drawn with
            the result and, when given, with ``initial``.
        command: the command line that produced the report, shown verbatim.
        initial: the initial guess, for "before" overlays.
        truth: ground truth, for an error table.
        data_label: where the data came from (path).
        slices: the objective along each axis through the result (:func:`cost_slices`).
        slices_note: why there are no slices, when ``slices`` is None.
    """
    body = [
        f"<h1>camlidar calibration report: {_esc(result.method)}</h1>",
        f"<p>data: <code>{_esc(data_label)}</code> &middot; camlidar {_esc(__version__)}</p>",
        f"<h2>Command</h2><pre>{_esc(command)}</pre>",
        "<h2>Result</h2>",
    ]
    body += [_extrinsic_section(e) for e in result.extrinsics]
    if truth is not None:
        body.append(_truth_section(result, truth))
    body.append(_overlay_section(views, result, initial))
    body.append(_clock_section(result))
    body.append(_slices_section(slices, slices_note))
    body.append(_kv_table("Diagnostics", dict(result.diagnostics)))
    body.append(_kv_table("Configuration", dict(result.config)))
    return (
        "<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
        f"<title>camlidar report: {_esc(result.method)}</title><style>{_CSS}</style>"
        "</head><body>\n" + "\n".join(body) + "\n</body></html>\n"
    )
