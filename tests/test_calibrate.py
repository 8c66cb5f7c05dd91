"""`combviz calibrate`: priors, regularization, the identifiability report, bounds and the
ensemble.  The end-to-end cases fit the Den Hartog oscillator (assets/designs/den_hartog.toml,
stiffened to wn = 100 rad/s and driven at 150 rad/s so a run is 0.6 s, ~0.1 s of compute), whose
contact load is its preload N exactly and whose rubbing velocity depends on mu and N only through
the friction force mu N (Den Hartog 1931)."""

import math

import numpy as np
import pytest
import tomli_w

from combviz.cli import main
from combviz.errors import InputError
from combviz.design.load import load_session
from combviz.calibration.calibrate import _evaluate, calibrate, identifiability, read_targets

W_DRIVE = 150.0  # rad/s
PERIOD = 2 * math.pi / W_DRIVE
PRELOAD = "contacts.pad.preload_n"
INERTIA = "bodies.block.inertia_kg_m2.xx"  # a slider: the block cannot turn, so it acts on nothing
MU_KEYS = ["contacts.pad.friction.mu_static", "contacts.pad.friction.mu_kinetic"]
ROBUST_KEY = "loads.drive.harmonics.0.amplitude"


def _session(tmp_path, **overrides):
    p = tmp_path / "dh.toml"
    p.write_text(tomli_w.dumps({
        "design": "den_hartog",
        "run": {"duration_s": 14 * PERIOD, "steady_window_s": 4 * PERIOD, "ramp_s": 0.0},
        "overrides": {"joints.rail.stiffness": 1.0e4,
                      "loads.drive.harmonics.0.frequency_hz": W_DRIVE / (2 * math.pi), **overrides},
    }))
    return p


def _targets(tmp_path, targets, parameters, settings=None, name="targets.toml"):
    t = tmp_path / name
    t.write_text(tomli_w.dumps({"targets": targets, "parameters": parameters,
                                "settings": {"max_evaluations": 60, **(settings or {})}}))
    return t


def _preload(**kw):
    return {PRELOAD: {"min": 0.2, "max": 3.0, "prior": 1.5, "prior_min": 0.5, "prior_max": 2.5,
                      "initial": 0.6, "reason": "test: a preload of 0.5-2.5 N", **kw}}


INERTIA_PARAM = {INERTIA: {"min": 1e-4, "max": 1.9e-3, "log": True, "prior": 1e-3,
                           "prior_min": 2.5e-4, "prior_max": 1.9e-3, "initial": 1.5e-3,
                           "reason": "test: an inertia about the slider axis"}}


def _velocity(session) -> float:
    res = _evaluate((session, {}, None))
    return res["groups"]["pad"]["mean_rubbing_velocity_m_s"]


# --- the report itself, against hand calculations -------------------------------------------

def test_identifiability_of_a_constructed_jacobian():
    """J (weighted residuals per unit-box step) = [[3, 0, 0], [0, 0, 0]], prior sigmas
    (0.1, 0.2, 0.05) in the unit box, targets to +-0.1: per prior sigma J_n = [[0.3, 0, 0], 0],
    so s = (0.3, 0, 0), C_00 = 1 / (1 + 0.3^2 / 0.1^2) = 0.1 (ratio 0.316), the others 1."""
    rep = identifiability(np.array([[3.0, 0.0, 0.0], [0.0, 0.0, 0.0]]), np.array([0.1, 0.2, 0.05]),
                          ["a", "b", "c"], tolerance=0.1)
    np.testing.assert_allclose(rep["singular_values"], [0.3, 0.0, 0.0], atol=1e-12)
    assert rep["ratio"]["a"] == pytest.approx(math.sqrt(0.1))
    assert rep["ratio"]["b"] == pytest.approx(1.0) and rep["ratio"]["c"] == pytest.approx(1.0)
    assert rep["determined"] == {"a": True, "b": False, "c": False}
    assert rep["determined_directions"] == 1 and rep["correlated"] == []


def test_identifiability_of_two_parameters_acting_through_one_combination():
    """One residual with J_n = [alpha, beta] per prior sigma: by Sherman-Morrison
    C = I - v v^T / (t^2 + alpha^2 + beta^2), so
    r = -alpha beta / sqrt((t^2 + beta^2)(t^2 + alpha^2))."""
    t, alpha, beta = 0.1, 0.6, 0.9
    sig = np.array([0.2, 0.3])
    rep = identifiability(np.array([[alpha / sig[0], beta / sig[1]]]), sig, ["p", "q"], tolerance=t)
    d = t**2 + alpha**2 + beta**2
    assert rep["ratio"]["p"] == pytest.approx(math.sqrt(1 - alpha**2 / d))
    assert rep["ratio"]["q"] == pytest.approx(math.sqrt(1 - beta**2 / d))
    r = -alpha * beta / math.sqrt((t**2 + beta**2) * (t**2 + alpha**2))
    (pair,) = rep["correlated"]
    assert (pair["a"], pair["b"]) == ("p", "q") and pair["r"] == pytest.approx(r)
    np.testing.assert_allclose(rep["singular_values"], [math.hypot(alpha, beta), 0.0], atol=1e-12)
    v0 = rep["directions"][0]
    assert abs(v0 @ np.array([alpha, beta])) == pytest.approx(math.hypot(alpha, beta))


# --- priors in the targets file ----------------------------------------------------------------

@pytest.mark.parametrize("drop", ["prior", "prior_min", "prior_max", "reason"])
def test_missing_prior_or_reason_is_an_input_error(tmp_path, drop):
    spec = _preload()
    del spec[PRELOAD][drop]
    t = _targets(tmp_path, {"pad": {"mean_load_n": 1.2}}, spec)
    with pytest.raises(InputError) as e:
        read_targets(t)
    assert e.value.file == str(t) and e.value.key == f'parameters."{PRELOAD}".{drop}'


def test_note_is_an_alias_of_reason_and_the_prior_range_is_checked(tmp_path):
    spec = _preload()
    spec[PRELOAD]["note"] = spec[PRELOAD].pop("reason")
    tg = read_targets(_targets(tmp_path, {"pad": {"mean_load_n": 1.2}}, spec))
    (p,) = tg.parameters
    assert p.reason.startswith("test") and p.prior_sigma == pytest.approx(0.5)  # (2.5 - 0.5) / 4
    bad = _preload(prior=2.8)  # outside its own prior range
    with pytest.raises(InputError, match="prior_min <= prior <= prior_max"):
        read_targets(_targets(tmp_path, {"pad": {"mean_load_n": 1.2}}, bad, name="b.toml"))
    t = _targets(tmp_path, {"pad": {"mean_load_n": 1.2}}, _preload(), {"regularisation": 0.1},
                 name="c.toml")
    with pytest.raises(InputError, match="unknown setting"):
        read_targets(t)


def test_missing_prior_exits_2_from_the_command(tmp_path, capsys):
    spec = _preload()
    del spec[PRELOAD]["prior"]
    t = _targets(tmp_path, {"pad": {"mean_load_n": 1.2}}, spec)
    out = tmp_path / "cal.toml"
    assert main(["calibrate", str(_session(tmp_path)), "--targets", str(t), "--out", str(out),
                 "--quiet", "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert f'parameters."{PRELOAD}".prior' in err and "Traceback" not in err
    assert not out.exists()


# --- the fit, end to end --------------------------------------------------------------------

@pytest.mark.parametrize("reg", [0.1, 0.0])
def test_determined_parameter_recovered_and_undetermined_one_stays_at_its_prior(tmp_path, reg):
    """Target: the contact load 1.2 N, i.e. preload N_t = 1.2 (the load is the preload).  The
    regularized least squares min ((N - N_t)/N_t)^2 + (lam (N - p)/sigma)^2 has the closed form
    N* = (1/N_t + lam^2 p/sigma^2) / (1/N_t^2 + lam^2/sigma^2) (p = 1.5, sigma = 0.5); without
    regularization N* = N_t.  The block's inertia about the slider axis does nothing: its column
    of J is 0, its ratio 1, and the prior term alone moves it from its start to its prior."""
    t = _targets(tmp_path, {"pad": {"mean_load_n": 1.2}}, {**_preload(), **INERTIA_PARAM},
                 {"regularization": reg})
    rep = calibrate(_session(tmp_path), t, tmp_path / "cal.toml", workers=1)
    nt, p, sig = 1.2, 1.5, 0.5
    n_star = (1 / nt + reg**2 * p / sig**2) / (1 / nt**2 + reg**2 / sig**2)
    assert rep["parameters"][PRELOAD]["value"] == pytest.approx(n_star, abs=2e-3)
    ident = rep["identifiability"]
    # per prior sigma the load residual changes by sigma / N_t; targets known to +-10 %
    s = sig / nt
    assert ident["singular_values"][0] == pytest.approx(s, rel=1e-3)
    assert ident["singular_values"][1] == pytest.approx(0.0, abs=1e-9)
    assert ident["ratio"][PRELOAD] == pytest.approx(1 / math.sqrt(1 + (s / 0.1) ** 2), rel=1e-3)
    assert ident["ratio"][INERTIA] == pytest.approx(1.0, abs=1e-9)
    assert ident["determined"] == {PRELOAD: True, INERTIA: False}
    inertia = rep["parameters"][INERTIA]["value"]
    assert inertia == pytest.approx(1e-3 if reg else 1.5e-3, rel=2e-3)
    assert any("2 free parameters for 1 targets" in w for w in rep["warnings"])
    # the prior terms are reported apart from the target residuals
    cal = load_session(tmp_path / "cal.toml").session.calibration
    assert [r["quantity"] for r in cal["residuals"]] == ["mean_load_n"]
    assert cal["prior_terms"][PRELOAD] == pytest.approx(reg * (n_star - p) / sig, abs=1e-3)
    idt = cal["identifiability"]
    assert idt["determined_directions"] == 1 and idt["free_parameters"] == 2 and idt["targets"] == 1
    assert idt["ratio"][INERTIA] == pytest.approx(1.0) and idt["determined"] == [PRELOAD]


@pytest.fixture(scope="module")
def product_fit(tmp_path_factory):
    """Only the rubbing velocity as target (the model's own at N = 1 N, mu = 0.5), preload and
    mu free (log, equal prior widths: factor 9 each): they act only through mu N."""
    tmp = tmp_path_factory.mktemp("product")
    session = _session(tmp)
    v = _velocity(session)
    params = {
        PRELOAD: {"min": 0.2, "max": 5.0, "log": True, "prior": 1.3, "prior_min": 1.3 / 3,
                  "prior_max": 3.9, "unit": "N", "reason": "test"},
        "mu": {"keys": MU_KEYS, "min": 0.1, "max": 1.5, "log": True, "prior": 0.4,
               "prior_min": 0.4 / 3, "prior_max": 1.2, "reason": "test"},
    }
    # a robust point: a 3 % stronger drive (about +6 % velocity), checked for every member too
    t = _targets(tmp, {"pad": {"mean_rubbing_velocity_m_s": v}}, params,
                 {"robust": [{ROBUST_KEY: 1.03}]})
    out = tmp / "cal.toml"
    rep = calibrate(session, t, out, workers=1, ensemble=3)
    return rep, session, out, v


def test_two_parameters_acting_through_their_product_are_strongly_correlated(product_fit):
    rep, _, _, _ = product_fit
    ident = rep["identifiability"]
    (pair,) = ident["correlated"]
    assert {pair["a"], pair["b"]} == {PRELOAD, "mu"} and pair["r"] < -0.9
    assert ident["determined_directions"] == 1  # ln N + ln mu, not either alone
    v = ident["directions"][0]
    assert abs(v[0]) == pytest.approx(abs(v[1]), rel=0.1) and v[0] * v[1] > 0
    assert ident["ratio"][PRELOAD] > 0.5 and ident["ratio"]["mu"] > 0.5
    n, mu = (rep["parameters"][k]["value"] for k in (PRELOAD, "mu"))
    # the product is what the target fixes: 0.5 N at the nominal point, a little more as the
    # fit splits the difference with the robust point's stronger drive
    assert 0.5 <= n * mu <= 0.53


def test_ensemble_members_fit_within_tolerance_and_differ(product_fit):
    """--ensemble 3: three members besides the best fit, each re-run on its own meets the 10 %
    tolerance at the nominal and the robust point; they lie along the undetermined ratio N / mu,
    at least half a prior sigma apart."""
    rep, session, out, v = product_fit
    ens = load_session(out).session.calibration["ensemble"]
    assert len(ens) == 3 and rep["ensemble_search"]["found"] == 3
    best = rep["parameters"]
    pts = []
    for m in ens:
        assert set(m["overrides"]) == {PRELOAD, *MU_KEYS}  # the group parameter expanded
        assert m["overrides"][MU_KEYS[0]] == m["overrides"][MU_KEYS[1]]
        worst = 0.0
        for extra in ({}, {ROBUST_KEY: 1.03}):  # the nominal and the robust point
            res = _evaluate((session, {**m["overrides"], **extra}, None))
            got = res["groups"]["pad"]["mean_rubbing_velocity_m_s"]
            assert abs(got / v - 1) <= 0.10
            worst = max(worst, abs(got / v - 1))
        assert worst == pytest.approx(m["max_abs_residual"], abs=1e-9)
        pts.append((math.log(m["overrides"][PRELOAD]), math.log(m["overrides"][MU_KEYS[0]])))
    pts.append((math.log(best[PRELOAD]["value"]), math.log(best["mu"]["value"])))
    sig = math.log(9.0) / 4  # the prior sigma of ln N and of ln mu
    for i, a in enumerate(pts):
        for b in pts[i + 1:]:
            assert math.dist(a, b) / sig >= 0.5 - 1e-9


@pytest.mark.parametrize("allow", [False, True])
def test_a_fit_pinned_at_a_bound_is_refused_or_warned(tmp_path, capsys, allow):
    """Target load 1.2 N but preload at most 1.0 N (and a weak prior): the fit ends on the bound."""
    spec = _preload(max=1.0, prior=0.8, prior_min=0.5, prior_max=0.9)
    t = _targets(tmp_path, {"pad": {"mean_load_n": 1.2}}, spec,
                 {"allow_at_bound": allow, "regularization": 0.01})
    out = tmp_path / "cal.toml"
    code = main(["calibrate", str(_session(tmp_path)), "--targets", str(t), "--out", str(out),
                 "--quiet", "--workers", "1"])
    err = capsys.readouterr().err
    if not allow:
        assert code == 2 and f'parameters."{PRELOAD}".max' in err and "Traceback" not in err
        assert not out.exists()
    else:
        assert code == 0 and "within 1 % of its hard bound" in err
        idt = load_session(out).session.calibration["identifiability"]
        assert idt["at_bound"] == [PRELOAD]
        assert idt["outside_prior"] == [PRELOAD]  # 1.0 > prior_max 0.9: warned and recorded
        assert "outside its prior range" in err


def test_ensemble_search_keeps_only_members_within_tolerance():
    """The ensemble search on a closed-form model (no simulation): residuals
    r = (4 (u0 - 0.5), 0.4 z1^2) with z1 = (u1 - 0.5) / 0.25 in prior sigmas, best fit
    (0.5, 0.5), prior sigmas 0.25: u0 is determined (s = 1), u1 is not, but steps along it beyond
    half a prior sigma break the 10 % tolerance (most candidates do).  Every kept member must
    meet it and lie >= 0.2 prior sigma (ensemble_min_distance) from the best fit and the others."""
    from combviz.calibration.calibrate import Targets, _ensemble

    def model(u):
        return np.array([4 * (u[0] - 0.5), 0.4 * ((u[1] - 0.5) / 0.25) ** 2])

    tried = []

    def run_many(us):
        tried.extend(us)
        return [model(u) for u in us]

    sig = np.array([0.25, 0.25])
    best = np.array([0.5, 0.5])
    ident = identifiability(np.array([[4.0, 0.0], [0.0, 0.0]]), sig, ["a", "b"], tolerance=0.1)
    assert ident["direction_determined"] == [True, False]
    tg = Targets(values={}, parameters=[], max_evaluations=1, run={}, path=None, tolerance=0.1,
                 ensemble_min_distance=0.2, ensemble_budget=60)
    members, search = _ensemble(3, tg, best, sig, ident, run_many,
                                lambda u: {"a": float(u[0]), "b": float(u[1])}, 1, lambda _m: None)
    assert search["found"] == len(members) == 3 and search["runs"] <= 60
    assert any(np.max(np.abs(model(u))) > 0.1 for u in tried)  # the search did meet failures
    zs = [np.array([0.0, 0.0])]
    for m in members:
        u = np.array([m["overrides"]["a"], m["overrides"]["b"]])
        assert np.max(np.abs(model(u))) <= 0.1
        assert m["max_abs_residual"] == pytest.approx(np.max(np.abs(model(u))))
        assert u[0] == pytest.approx(0.5)  # only the undetermined direction is sampled
        z = (u - best) / sig
        assert all(np.linalg.norm(z - o) >= 0.2 for o in zs)
        zs.append(z)


def test_ensemble_margin_keeps_members_as_good_as_a_best_fit_that_misses_the_tolerance():
    """A model whose best fit misses the 10 % tolerance (a residual of 0.3 that no parameter
    moves): without a margin no member qualifies; with ensemble_margin 0.05 a member is kept
    when each residual is within max(0.1, |best's| + 0.05), i.e. 0.35 for the first and 0.1 for
    the second, and none beyond."""
    from combviz.calibration.calibrate import Targets, _ensemble

    def model(u):
        return np.array([0.3 + 0.2 * ((u[1] - 0.5) / 0.25) ** 2, 0.4 * ((u[1] - 0.5) / 0.25) ** 2])

    sig, best = np.array([0.25, 0.25]), np.array([0.5, 0.5])
    ident = identifiability(np.array([[0.0, 0.0], [0.0, 0.0]]), sig, ["a", "b"], tolerance=0.1)
    free = lambda u: {"a": float(u[0]), "b": float(u[1])}  # noqa: E731
    kw = dict(values={}, parameters=[], max_evaluations=1, run={}, path=None, tolerance=0.1,
              ensemble_min_distance=0.2, ensemble_budget=40)
    res_best = model(best)
    none, _ = _ensemble(3, Targets(**kw), best, sig, ident, lambda us: [model(u) for u in us],
                        free, 1, lambda _m: None)
    assert none == []
    limit = np.maximum(0.1, np.abs(res_best) + 0.05)
    members, search = _ensemble(3, Targets(**kw, ensemble_margin=0.05), best, sig, ident,
                                lambda us: [model(u) for u in us], free, 1, lambda _m: None,
                                limit=limit)
    assert len(members) == 3 and "best fit" in search["acceptance"]
    for m in members:
        r = model(np.array([m["overrides"]["a"], m["overrides"]["b"]]))
        assert abs(r[0]) <= 0.35 + 1e-12 and abs(r[1]) <= 0.1 + 1e-12


def test_the_shipped_ms9e_targets_give_every_parameter_a_prior_and_a_reason():
    from pathlib import Path

    from combviz.design.load import load_session as _load

    repo = Path(__file__).resolve().parents[1]
    sess = _load(repo / "sessions" / "ms9e_uncalibrated.toml")
    tg = read_targets(repo / "assets" / "targets" / "ms9e.toml", sess.raw_design)
    # fewer free parameters than the 10 targets; the pressure areas and directions follow from
    # the geometry, the phases from the acoustic model (its source position is the one fitted)
    assert len(tg.parameters) == 8 < len(tg.values)
    keys = {k for p in tg.parameters for k in p.keys}
    assert not keys & {"operating_point.a2_ratio", "operating_point.a3_ratio", "operating_point.psi_rad",
                       "operating_point.xi_rad", "operating_point.f2_yaw_rad"}
    for p in tg.parameters:
        assert p.lo <= p.prior <= p.hi and p.prior_lo < p.prior_hi and len(p.reason) > 20, p.key
        assert p.prior_lo <= p.initial <= p.prior_hi, p.key  # the fit lies inside its prior range


def test_max_evaluations_0_reports_at_the_start_values(tmp_path):
    """No fit: the parameters stay at their start values and the report is made there (the
    load's singular value is sigma / N_t = 0.5 / 1.2 at any N, the residual (N - N_t) / N_t being
    linear), from 1 + 2 finite-difference runs."""
    t = _targets(tmp_path, {"pad": {"mean_load_n": 1.2}}, {**_preload(), **INERTIA_PARAM},
                 {"max_evaluations": 0})
    rep = calibrate(_session(tmp_path), t, tmp_path / "cal.toml", workers=1)
    assert rep["parameters"][PRELOAD]["value"] == pytest.approx(0.6)
    assert rep["parameters"][INERTIA]["value"] == pytest.approx(1.5e-3)
    assert rep["evaluations"] == 3 and rep["optimizer"].startswith("none")
    assert rep["residuals"][0]["residual"] == pytest.approx(0.6 / 1.2 - 1, abs=1e-9)
    assert rep["identifiability"]["singular_values"][0] == pytest.approx(0.5 / 1.2, rel=1e-3)


def test_ensemble_candidates_draw_the_uncertain_inputs_and_keep_only_those_that_fit():
    """Drawn inputs (the acoustic model's exit Mach number, say): each candidate draws x
    uniformly in 0.1..0.3 beside its step along the undetermined direction; the closed-form
    model's residual (x - 0.17) / 0.3 rejects draws beyond 0.2 from 0.17 at a 10 % tolerance.
    Every member carries its draw, within range and within what the targets admit, and the
    draws differ between members; the free parameters are stepped as without draws."""
    from combviz.calibration.calibrate import Drawn, Targets, _ensemble

    def model(u, x):
        return np.array([4 * (u[0] - 0.5), 0.1 * ((u[1] - 0.5) / 0.25) ** 2, (x - 0.17) / 0.3])

    seen = []

    def run_many(us, extras):
        seen.extend(e["x"] for e in extras)
        return [model(u, e["x"]) for u, e in zip(us, extras, strict=True)]

    sig, best = np.array([0.25, 0.25]), np.array([0.5, 0.5])
    ident = identifiability(np.array([[4.0, 0.0], [0.0, 0.0]]), sig, ["a", "b"], tolerance=0.1)
    tg = Targets(values={}, parameters=[], max_evaluations=1, run={}, path=None, tolerance=0.1,
                 ensemble_min_distance=0.2, ensemble_budget=60,
                 drawn=(Drawn("x", 0.10, 0.30, "exit Mach number"),))
    members, search = _ensemble(4, tg, best, sig, ident, run_many,
                                lambda u: {"a": float(u[0]), "b": float(u[1])}, 1, lambda _m: None)
    assert len(members) == 4 and search["drawn"] == {"x": [0.10, 0.30]}
    assert min(seen) >= 0.10 and max(seen) <= 0.30 and max(seen) - min(seen) > 0.1
    assert any(abs(x - 0.17) > 0.03 for x in seen)  # some draws were rejected by their run
    xs = [m["overrides"]["x"] for m in members]
    assert len(set(xs)) == 4
    for m in members:
        u = np.array([m["overrides"]["a"], m["overrides"]["b"]])
        assert np.max(np.abs(model(u, m["overrides"]["x"]))) <= 0.1
        assert u[0] == pytest.approx(0.5)


def test_the_shipped_targets_fit_the_source_and_a_drawn_input_is_refused_as_free(tmp_path):
    """The shipped targets fit the flame's source position (the MS9E determines it) and draw no
    acoustic input (drawn over their ranges, none of 60 candidates met the targets: the
    targets file says so); a [drawn] table is read, and refused when it is also a free
    parameter or its range is reversed."""
    from pathlib import Path

    import tomli_w

    repo = Path(__file__).resolve().parents[1]
    tg = read_targets(repo / "assets" / "targets" / "ms9e.toml")
    assert not tg.drawn
    src = [p for p in tg.parameters if "operating_point.acoustics.source_x_m" in p.keys]
    assert len(src) == 1
    ok = {"targets": {"hula_top": {"mean_load_n": 100.0}},
          "parameters": {"hula.lost_preload_n": {"min": 0, "max": 80, "prior": 30, "prior_min": 0,
                                                 "prior_max": 60, "reason": "stress relaxation"}},
          "drawn": {"operating_point.acoustics.exit_mach": {"min": 0.10, "max": 0.30,
                                                            "reason": "choked exit"}}}
    p = tmp_path / "ok.toml"
    p.write_text(tomli_w.dumps(ok))
    assert {d.key: (d.lo, d.hi) for d in read_targets(p).drawn} == {
        "operating_point.acoustics.exit_mach": (0.10, 0.30)}
    bad = {"targets": {"hula_top": {"mean_load_n": 100.0}},
           "parameters": {"hula.lost_preload_n": {"min": 0, "max": 80, "prior": 30, "prior_min": 0,
                                                  "prior_max": 60, "reason": "stress relaxation"}},
           "drawn": {"hula.lost_preload_n": {"min": 0, "max": 50, "reason": "drawn and fitted"}}}
    p = tmp_path / "t.toml"
    p.write_text(tomli_w.dumps(bad))
    with pytest.raises(InputError, match="may not also be a free parameter"):
        read_targets(p)
    bad["drawn"] = {"operating_point.acoustics.exit_mach": {"min": 0.3, "max": 0.1,
                                                            "reason": "reversed range"}}
    p.write_text(tomli_w.dumps(bad))
    with pytest.raises(InputError, match="min < max"):
        read_targets(p)
