"""Injury criteria: HIC against closed forms and a brute-force search, Nij/Nkm at their intercepts, NIC on a sine."""
import json

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from hn_pin.channels import C
from hn_pin.criteria import G, HYBRID_III_50M, NKM_INTERCEPTS, hic, nic, nij, nkm, summary


def half_sine(t, amp_g, t_on, dur):
    """A half-sine pulse of amp_g (g) from t_on over dur (s), zero elsewhere; in m/s^2."""
    s = np.clip((t - t_on) / dur, 0.0, 1.0)
    return amp_g * G * np.sin(np.pi * s)


def hic_brute(t, a_g, w_max):
    """Independent HIC: every pair of samples, integral by np.trapezoid on the slice."""
    best = (-1.0, None, None)
    for i in range(t.size):
        for j in range(i + 1, t.size):
            w = t[j] - t[i]
            if w > w_max + 1e-12:
                break
            avg = np.trapezoid(a_g[i:j + 1], t[i:j + 1]) / w
            v = w * max(avg, 0.0) ** 2.5
            if v > best[0]:
                best = (v, t[i], t[j])
    return best


# --- HIC ---------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("amp, w", [(60.0, 0.015), (25.0, 0.036)])
def test_hic_constant_acceleration(amp, w):
    t = np.linspace(0.0, 0.05, 501)  # 0.1 ms steps, longer than the window
    val, t1, t2 = hic(t, np.full(t.size, amp * G), max_window=w)
    assert val == pytest.approx(amp**2.5 * w, rel=1e-12)
    assert t2 - t1 == pytest.approx(w, abs=1e-12)


@pytest.mark.parametrize("kind", ["half_sine", "random"])
def test_hic_matches_brute_force(kind, rng):
    t = np.linspace(0.0, 0.06, 61)  # coarse: 1 ms steps
    a = half_sine(t, 80.0, 0.01, 0.03) if kind == "half_sine" else rng.uniform(0, 100, t.size) * G
    ref = hic_brute(t, a / G, 0.015)
    val, t1, t2 = hic(t, a)
    assert val == pytest.approx(ref[0], rel=1e-12)
    assert (t1, t2) == pytest.approx(ref[1:], abs=1e-12)


def hic_every_start(t, a, w_max):
    """hic's sum, every start of every window length evaluated (no start left out): the same operations."""
    h = (t[-1] - t[0]) / (t.size - 1)
    ag = a / G
    cum = np.concatenate(([0.0], np.cumsum(0.5 * (ag[1:] + ag[:-1]) * h)))
    best, i1, i2 = -1.0, 0, 1
    for k in range(1, min(int(np.floor(w_max / h * (1 + 1e-9))), t.size - 1) + 1):
        val = k * h * np.maximum((cum[k:] - cum[:-k]) / (k * h), 0.0) ** 2.5
        i = int(np.argmax(val))
        if val[i] > best:
            best, i1, i2 = float(val[i]), i, i + k
    return best, float(t[i1]), float(t[i2])


@pytest.mark.parametrize("compiled", [False, True], ids=["numpy", "compiled"])
@pytest.mark.parametrize("kind", ["random", "plateaus", "zero", "constant", "pulse"])
def test_hic_equals_every_start_evaluated(kind, compiled, rng, monkeypatch):
    """hic takes the power only where the mean can reach the maximum: value and window are those of
    evaluating every start, also where equal means tie (plateaus, a constant, zero); in both forms of the
    search, numpy's (bit for bit) and the compiled one that a process running numba takes (hn_pin._jit:
    the same window; the value to 2 ulp, as its pow is the C library's and numpy's may be a SIMD one)."""
    import hn_pin._jit as kernels
    import hn_pin.iso18571 as iso
    monkeypatch.setattr(iso, "compiled_kernels", lambda worth_loading=False: kernels if compiled else None)
    t = np.arange(1500) * 1e-4
    a = {"random": rng.uniform(0, 500, t.size), "plateaus": np.round(rng.uniform(0, 4, t.size)) * G,
         "zero": np.zeros(t.size), "constant": np.full(t.size, 123.0),
         "pulse": half_sine(t, 60.0, 0.02, 0.05) + rng.uniform(0, 1e-9, t.size)}[kind]
    for w in (0.015, 0.036, 0.002):
        got, want = hic(t, a, w), hic_every_start(t, a, w)
        if compiled:
            assert got[1:] == want[1:] and got[0] == pytest.approx(want[0], rel=4.5e-16, abs=0.0), (kind, w)
        else:
            assert got == want, (kind, w)


@pytest.mark.parametrize("dur", [0.030, 0.010])  # longer and shorter than the 15 ms window
def test_hic_half_sine_closed_form(dur):
    amp, t_on = 80.0, 0.005
    t = np.linspace(0.0, 0.05, 5001)  # 10 us steps
    val, t1, t2 = hic(t, half_sine(t, amp, t_on, dur))

    def hic_w(w):  # the centred window of width w is optimal for the symmetric pulse
        avg = 2 * amp * dur / (np.pi * w) * np.sin(np.pi * w / (2 * dur))
        return w * avg**2.5
    res = minimize_scalar(lambda w: -hic_w(w), bounds=(1e-5, min(0.015, dur)), method="bounded",
                          options={"xatol": 1e-10})
    assert val == pytest.approx(-res.fun, rel=1e-4)
    assert t2 - t1 == pytest.approx(res.x, abs=2e-5)
    assert t_on <= t1 < t2 <= t_on + dur  # the window lies inside the pulse
    assert 0.5 * (t1 + t2) == pytest.approx(t_on + dur / 2, abs=1e-5)


def test_hic_on_a_long_record_is_the_continuous_optimum():
    """10 000 samples at 20 us with the HIC36 window (1800 window lengths): the grid maximum is the
    continuous optimum of the half-sine within the grid's resolution. (Speed is measured by the benchmark,
    as ratios; a wall-clock bound in a test fails on a loaded machine.)"""
    amp, t_on, dur = 50.0, 0.05, 0.02
    t = np.linspace(0.0, 0.2, 10001)
    val, t1, t2 = hic(t, half_sine(t, amp, t_on, dur), max_window=0.036)

    def hic_w(w):  # centred window of width w: the optimum for the symmetric pulse; avg in g
        avg = amp * 2 * dur / (np.pi * w) * (np.sin(np.pi * w / (2 * dur)) if w <= dur else 1.0)
        return w * avg**2.5
    res = minimize_scalar(lambda w: -hic_w(w), bounds=(1e-5, 0.036), method="bounded", options={"xatol": 1e-10})
    assert val == pytest.approx(-res.fun, rel=1e-4)
    assert t2 - t1 == pytest.approx(res.x, abs=4e-5)
    assert 0.5 * (t1 + t2) == pytest.approx(t_on + dur / 2, abs=2e-5)


def test_hic_rejects_bad_input():
    t = np.linspace(0.0, 0.05, 51)
    a = np.full(t.size, 10 * G)
    t_bad = t.copy()
    t_bad[10] += 2e-4
    for tt, aa, w in [(t_bad, a, 0.015),            # non-uniform
                      (t[::-1], a, 0.015),          # unsorted
                      (t, np.r_[a[:-1], np.nan], 0.015),
                      (t, a, -0.015), (t, a, 0.0), (t, a, np.nan),
                      (t, a, 1e-4),                 # shorter than a step
                      (t, -a, 0.015),               # a resultant cannot be negative
                      (t, a[:-1], 0.015)]:
        with pytest.raises(ValueError):
            hic(tt, aa, w)


# --- Nij ---------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("fz, my, modes", [
    (HYBRID_III_50M["tension"], 0.0, {"NTF", "NTE"}),
    (-HYBRID_III_50M["compression"], 0.0, {"NCF", "NCE"}),
    (0.0, HYBRID_III_50M["flexion"], {"NTF", "NCF"}),
    (0.0, -HYBRID_III_50M["extension"], {"NTE", "NCE"}),
])
def test_nij_pure_intercepts(fz, my, modes):
    r = nij([fz], [my])
    assert r["max"] == pytest.approx(1.0, rel=1e-12)
    assert r["mode"] in modes and r[r["mode"]] == r["max"]


def test_nij_modes():
    c = HYBRID_III_50M
    fz = 0.5 * np.array([c["tension"], c["tension"], -c["compression"], -c["compression"], 0.2 * c["tension"]])
    my = np.array([0.5 * c["flexion"], -0.5 * c["extension"], 0.4 * c["flexion"], -0.3 * c["extension"], 0.0])
    r = nij(fz, my)
    assert r["NTF"] == pytest.approx(1.0) and r["NTE"] == pytest.approx(1.0)
    assert r["NCF"] == pytest.approx(0.9) and r["NCE"] == pytest.approx(0.8)
    assert r["max"] == pytest.approx(1.0) and r["index"] in (0, 1)
    assert nij([c["tension"]], [0.0])["NCE"] == 0.0  # a mode that never occurs


# --- Nkm ---------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("fx_hn, my, modes", [
    (-NKM_INTERCEPTS["shear"], 0.0, {"NFA", "NEA"}),  # hn-pin Fx < 0: the neck pushes the head forward, anterior
    (NKM_INTERCEPTS["shear"], 0.0, {"NFP", "NEP"}),
    (0.0, NKM_INTERCEPTS["flexion"], {"NFA", "NFP"}),
    (0.0, -NKM_INTERCEPTS["extension"], {"NEA", "NEP"}),
])
def test_nkm_pure_intercepts(fx_hn, my, modes):
    r = nkm([fx_hn], [my])
    assert r["max"] == pytest.approx(1.0, rel=1e-12)
    assert r["mode"] in modes
    r_j = nkm([-fx_hn], [my], fx_convention="j211")  # the same load in J211 polarity
    assert r_j["mode"] == r["mode"] and r_j["max"] == r["max"]


def test_nkm_modes_and_sign_convention():
    s, f, e = NKM_INTERCEPTS["shear"], NKM_INTERCEPTS["flexion"], NKM_INTERCEPTS["extension"]
    fx_j = 0.5 * np.array([s, -s, s, -s])  # J211: anterior, posterior, anterior, posterior
    my = np.array([0.5 * f, 0.3 * f, -0.5 * e, -0.2 * e])
    r = nkm(fx_j, my, fx_convention="j211")
    assert (r["NFA"], r["NFP"], r["NEA"], r["NEP"]) == pytest.approx((1.0, 0.8, 1.0, 0.7))
    r_hn = nkm(-fx_j, my)  # hn-pin polarity of the same loads
    assert all(r_hn[k] == pytest.approx(r[k]) for k in ("NFA", "NFP", "NEA", "NEP"))
    assert nkm(fx_j, my)["max"] == pytest.approx(r["max"])  # the overall max ignores the shear sign
    with pytest.raises(ValueError):
        nkm(fx_j, my, fx_convention="iso")


# --- NIC ---------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("amp", [0.02, 0.2])  # max at the sine peak / inside the half period (amp > 0.1 m)
def test_nic_sine(amp):
    w = 2 * np.pi * 8.0
    t = np.linspace(0.0, 2 * np.pi / w, 2001)
    x = amp * np.sin(w * t)
    th = np.linspace(0.0, 2 * np.pi, 200001)
    # published sign: a_rel = a(T1) - a(head) = -x'', v_rel = -x'
    ana = 0.2 * amp * w**2 * np.sin(th) + (amp * w * np.cos(th)) ** 2
    ana_brief = 0.2 * (-amp * w**2 * np.sin(th)) + (amp * w * np.cos(th)) ** 2
    val, tm = nic(t, x)
    assert val == pytest.approx(ana.max(), rel=1e-4)
    assert val == pytest.approx(ana_brief.max(), rel=1e-4)  # over a whole period both signs agree
    assert ana[np.argmin(np.abs(th - w * tm))] == pytest.approx(val, rel=1e-3)
    # over the first half period (x >= 0) the sign matters: the published one is used
    half = th <= np.pi
    val_h, tm_h = nic(t, x, window=(0.0, np.pi / w))
    assert tm_h <= np.pi / w
    assert val_h == pytest.approx(ana[half].max(), rel=1e-4)
    assert val_h > ana_brief[half].max() * 1.01


def test_nic_rejects_bad_input():
    t = np.linspace(0.0, 0.1, 101)
    x = 0.01 * np.sin(30 * t)
    for args in [(t, x, (0.2, 0.3)), (t, x, (0.05, 0.01)), (t, np.r_[x[:-1], np.nan], None),
                 (t[::-1], x, None), (t[:-1], x, None)]:
        with pytest.raises(ValueError):
            nic(*args)


# --- summary -----------------------------------------------------------------------------------------------------

def test_summary_json_ready():
    t = np.linspace(0.0, 0.2, 2001)
    ch = {C["head_ar"]: half_sine(t, 30.0, 0.05, 0.04),
          C["upper_fz"]: 800 * np.sin(40 * t), C["upper_my"]: 20 * np.sin(25 * t),
          C["upper_fx"]: -300 * np.sin(30 * t), C["oc_t1_x"]: -0.04 * np.sin(np.pi * t / 0.2) ** 2}
    s = summary(ch, t)
    json.dumps(s)
    assert s["HIC15"] == pytest.approx(hic(t, ch[C["head_ar"]])[0])
    assert s["Nij"] == max(s["Nij_modes"].values()) and s["Nkm"] == max(s["Nkm_modes"].values())
    assert s["NIC_m2_s2"] == pytest.approx(nic(t, ch[C["oc_t1_x"]])[0])
    assert all(isinstance(v, float) for v in [s["HIC15"], *s["HIC15_window_s"], s["Nij"], s["Nkm"],
                                              s["NIC_m2_s2"], s["NIC_time_s"], *s["thresholds"].values()])
    assert set(s["thresholds"]) >= {"HIC15", "Nij", "Nkm", "NIC_m2_s2"}
