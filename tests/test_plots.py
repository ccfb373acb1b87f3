"""gqcar.plots: the object API only (no pyplot, no backend switch), atomic 0644 files."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gqcar.errors import InputError
from gqcar.plots.response import plot_variants
from gqcar.plots.style import savefig, subplots

ROOT = Path(__file__).resolve().parents[1]


def _curves():
    f = np.geomspace(0.1, 100.0, 50)
    s = 2j * np.pi * f
    wn, z = 2 * np.pi * 1.5, 0.3  # a second-order low-pass: |G(0)| = 1, peak near 1.5 Hz
    G = wn**2 / (s**2 + 2 * z * wn * s + wn**2)
    t = np.linspace(0.0, 2.0, 100)
    y = 1.0 - np.exp(-z * wn * t) * np.cos(wn * np.sqrt(1 - z**2) * t)
    return f, {"a": G, "b": 0.5 * G}, t, {"a": y, "b": 0.5 * y}


_PROBE = """
import json, sys
import matplotlib
matplotlib.use("svg")  # the user's choice, as a notebook would set its own
import numpy as np
from gqcar.plots.response import plot_variants
f = np.geomspace(0.1, 10, 20); G = 1 / (1 + 1j * f); t = np.linspace(0, 1, 20)
plot_variants(f, {"x": G}, t, {"x": t}, sys.argv[1], "probe")
fig = plot_variants(f, {"x": G}, t, {"x": t}, None, "probe")
print(json.dumps({"backend": matplotlib.get_backend(), "pyplot": "matplotlib.pyplot" in sys.modules,
                  "figure": type(fig).__module__ + "." + type(fig).__name__}))
"""


def test_the_users_backend_is_left_alone(tmp_path):
    """Issue: plots/style.py called matplotlib.use("Agg") on import (notebook users lost theirs)."""
    out = tmp_path / "p.png"
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    proc = subprocess.run(
        [sys.executable, "-c", _PROBE, str(out)],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got == {"backend": "svg", "pyplot": False, "figure": "matplotlib.figure.Figure"}
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_files_are_atomic_and_0644(tmp_path):
    f, G, t, y = _curves()
    old = os.umask(0o022)
    try:
        for suffix, magic in ((".png", b"\x89PNG"), (".pdf", b"%PDF"), (".svg", b"<?xml")):
            p = plot_variants(f, G, t, y, tmp_path / f"v{suffix}", "two variants")
            assert p == tmp_path / f"v{suffix}" and p.read_bytes().startswith(magic)
            assert p.stat().st_mode & 0o777 == 0o644
    finally:
        os.umask(old)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.pdf", "v.png", "v.svg"]


def test_bad_targets_are_input_errors(tmp_path):
    fig, _ = subplots(1, 2)
    with pytest.raises(InputError, match=r"unknown image format 'jpgx'"):
        savefig(fig, tmp_path / "a.jpgx")
    with pytest.raises(InputError, match=r"does not exist"):
        savefig(fig, tmp_path / "missing" / "a.png")
    (tmp_path / "d.png").mkdir()
    with pytest.raises(InputError, match=r"is a directory"):
        savefig(fig, tmp_path / "d.png")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.png"]


def test_figure_without_path_has_the_data():
    f, G, t, y = _curves()
    fig = plot_variants(f, G, t, y, None, "two variants")
    ax_mag, ax_ph, ax_step = fig.axes
    np.testing.assert_allclose(ax_mag.lines[0].get_ydata(), np.abs(G["a"]), rtol=1e-15)
    np.testing.assert_allclose(ax_step.lines[1].get_ydata(), y["b"], rtol=1e-15)
    # phase of the low-pass: 0 deg at low frequency, towards -180 deg at high
    ph = ax_ph.lines[0].get_ydata()
    assert ph[0] == pytest.approx(np.degrees(np.angle(G["a"][0])), abs=1e-9) and ph[-1] < -170
    assert [t.get_text() for t in ax_mag.get_legend().get_texts()] == ["a", "b"]


def _one_pair_fit(input_models: dict[str, str]):
    """A stand-in for an Identified fit: one pole pair, hand-set residues, FL and RL tests."""
    from types import SimpleNamespace

    from gqcar.modal import ModalModel

    sigma, omega = 2.0, 12.0
    rng = np.random.default_rng(5)
    res = (rng.normal(size=(4, 4)) + 1j * rng.normal(size=(4, 4)))[:, :, None] * 1e-6
    D = rng.normal(size=(4, 4)) * 1e-7
    model = ModalModel([sigma], [omega], res, D)
    t = np.linspace(0.0, 1.5, 76)
    tests = {}
    for e in input_models:
        # a force that is 1 kN from t = 0 on with a 2 % ripple: measured and ideal differ
        force = 1000.0 * (1.0 + 0.02 * np.sin(9.0 * t))
        tests[e] = SimpleNamespace(
            time_s=t, force_N=force, step_force_N=1000.0, receptance_m_per_N=np.zeros((4, t.size))
        )
    ident = SimpleNamespace(
        tests=_Tests(tests),
        fit=SimpleNamespace(n_pairs=1),
        model=model,
        input_models=dict(input_models),
    )
    return ident, (sigma, omega, res, D), t


class _Tests(dict):
    """``tests[e]`` and ``tests.excited``, as :class:`gqcar.steptests.StepTests` offers them."""

    @property
    def excited(self):
        return tuple(self)


def test_plot_fit_draws_the_input_model_each_test_was_fitted_to():
    """An ideal-step test: the closed-form step response, written out here from eq. (1);
    a measured test: the response to its force (differs by the ripple)."""
    from gqcar.corners import CORNERS
    from gqcar.plots.fit import MM_PER_KN, plot_fit

    ident, (sigma, omega, res, D), t = _one_pair_fit({"FL": "step", "RL": "measured"})
    fig = plot_fit(ident, None)
    ax_fl, ax_rl = fig.axes[:2]
    p = -sigma + 1j * omega
    e = CORNERS.index("FL")
    # x(t) = 2 Re(r (e^{pt} - 1) / p) + D per newton of an ideal step
    expected = 2.0 * (res[e, :, 0][:, None] * (np.exp(p * t) - 1.0) / p).real + D[e][:, None]
    fitted = [line.get_ydata() for line in ax_fl.lines[1::2]]  # data, fit per channel
    np.testing.assert_allclose(np.array(fitted) / MM_PER_KN, expected, rtol=1e-12, atol=1e-18)
    er = CORNERS.index("RL")
    step_rl = 2.0 * (res[er, :, 0][:, None] * (np.exp(p * t) - 1.0) / p).real + D[er][:, None]
    drawn_rl = np.array([line.get_ydata() for line in ax_rl.lines[1::2]]) / MM_PER_KN
    # the ripple's share: the static term alone moves by 2 % of D at the ripple's peaks
    assert np.max(np.abs(drawn_rl - step_rl)) > 1e-3 * np.max(np.abs(step_rl))
    # at t = 0 the body is at rest and the force is 1 kN: only the static term shows
    np.testing.assert_allclose(drawn_rl[:, 0], D[er], rtol=1e-12)
