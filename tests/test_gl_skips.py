"""Validates that the GL renderer honours every effect the planner skips at zero GPU cost:
an effect that is off issues none of its GL work (its pass is not invoked, its shader code
is not in the variant drawn), where the same frame with it on does.

The check is structural — which passes and shader variants a frame runs, counted by spies
on the pass methods — so it holds on any GL implementation and asserts no wall-clock time.
Aberration is CPU-side only (renderer.stars.project_stars moves the splats), so it has no
GL work to skip.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from collections.abc import Callable, Iterator

import numpy as np
import pytest
from gl_fixtures import gl_renderer  # noqa: F401 (fixture)

from renderer.gl.coma_pass import ComaPass
from renderer.gl.frame import GLRenderer
from renderer.gl.nucleus_pass import NucleusPass
from renderer.gl.shadow_map import SunShadowMap
from renderer.gl.star_pass import StarPass, StarSplats
from renderer.gl.tail_layer import TailLayer
from renderer.grains import GrainStreaks
from renderer.scene import CameraPose, Effects, Jets, Scene
from renderer.scene_yaml import load_scene
from renderer.tail import TailCache

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]
ALL_ON = Effects(**{f.name: True for f in dataclasses.fields(Effects)})


@pytest.fixture
def spies(monkeypatch: pytest.MonkeyPatch) -> Iterator[tuple[Counter, list]]:
    """Counts calls of each pass method and records the coma shader variants drawn."""
    calls: Counter = Counter()
    variants: list[tuple] = []

    def spy(cls: type, name: str, record: Callable[..., None] | None = None) -> None:
        original = getattr(cls, name)

        def wrapped(self: object, *args: object, **kwargs: object) -> object:
            calls[f"{cls.__name__}.{name}"] += 1
            if record is not None:
                record(*args)
            return original(self, *args, **kwargs)

        monkeypatch.setattr(cls, name, wrapped)

    for cls, name in ((StarPass, "render"), (NucleusPass, "upload"), (NucleusPass, "render"),
                      (SunShadowMap, "render"), (TailLayer, "prepare"), (ComaPass, "render")):
        spy(cls, name)
    spy(ComaPass, "_draw", lambda key, *rest: variants.append(key))
    yield calls, variants


def _scene() -> Scene:
    """The demo's scene at 4000 km on a 128² grid (nucleus ~3 px), jets of strength 5."""
    scene = load_scene(ROOT / "campaigns/scenes/close.yaml")
    pose = CameraPose.looking_at((-4000.0, 1000.0, 0.0), (0.0, 0.0, 0.0),
                                 v_CN_N_km_s=(70.0, 0.0, 0.0))
    comet = dataclasses.replace(scene.comet, jets=Jets(strength=5.0))
    return dataclasses.replace(scene, pose=pose, comet=comet,
                               camera=scene.camera.with_size(128, 128))


def _render(r: GLRenderer, scene: Scene, **off: bool) -> None:
    fx = dataclasses.replace(ALL_ON, **{k: False for k in off})
    scene = dataclasses.replace(scene, effects=fx)
    stars = StarSplats.of([20.3, 90.7], [30.2, 100.5], [1e-13, 2e-13])
    tail = TailCache().get(scene)
    one = [np.array([v]) for v in (40.0, 41.0, 40.5, 41.5, 1e-13)]  # a grain's streak
    grains = GrainStreaks(*one, np.array([40.0, 41.0]), np.array([40.5, 41.5]),
                          np.array([5e-14, 5e-14]), np.zeros(2, dtype=np.int64))
    r.render(scene, stars=stars, read_geometry=False, tail_map=tail, grains=grains)


def test_every_pass_runs_with_every_effect_on(gl_renderer: GLRenderer, spies) -> None:  # noqa: F811
    """Validation Test Description: with every switch on, the frame runs the nucleus
    pass and its Sun depth map, the star and grain splats, the tail layer, and a coma
    variant with the shadow and the jets: the counts below are what the skips remove."""
    calls, variants = spies
    _render(gl_renderer, _scene())
    assert calls["NucleusPass.upload"] == 1 and calls["NucleusPass.render"] == 1
    assert calls["SunShadowMap.render"] == 1
    assert calls["StarPass.render"] == 2  # the stars, the grains
    assert calls["TailLayer.prepare"] == 1
    assert any(key[2] for key in variants)  # the shadow's code
    assert any(key[4] > 0 for key in variants)  # the jets' cones


@pytest.mark.parametrize("off, absent", [
    ("stars", {"StarPass.render": 1}),  # the grains' splats remain
    ("grains", {"StarPass.render": 1}),  # the stars' remain
    ("tail", {"TailLayer.prepare": 0}),
])
def test_a_skipped_layer_issues_no_gl_work(gl_renderer: GLRenderer, spies, off: str,  # noqa: F811
                                           absent: dict[str, int]) -> None:
    """Validation Test Description: with the stars, the grains or the tail off, the frame
    draws one splat pass fewer or never prepares the tail texture (given the same inputs)."""
    calls, _ = spies
    _render(gl_renderer, _scene(), **{off: False})
    for name, n in absent.items():
        assert calls[name] == n, (off, dict(calls))


def test_skipped_shadow_and_jets_leave_the_coma_shader(gl_renderer: GLRenderer, spies) -> None:  # noqa: F811
    """Validation Test Description: with the shadow and the jets off, no coma variant the
    frame draws holds the shadow's or the jets' code (the variants are compiled per case)."""
    calls, variants = spies
    _render(gl_renderer, _scene(), shadow=False, jets=False)
    assert variants and not any(key[2] for key in variants)
    assert not any(key[4] for key in variants)


def test_a_skipped_mesh_draws_only_the_disc(gl_renderer: GLRenderer, spies) -> None:  # noqa: F811
    """Validation Test Description: with nucleus_mesh off the frame neither uploads nor
    draws the mesh nor its Sun depth map: the nucleus is one more splat in the star pass."""
    calls, _ = spies
    _render(gl_renderer, _scene(), nucleus_mesh=False, grains=False)
    assert calls["NucleusPass.upload"] == 0 and calls["NucleusPass.render"] == 0
    assert calls["SunShadowMap.render"] == 0
    assert calls["StarPass.render"] == 1  # the stars and the disc, one pass


def _disc_irradiance_world(scene: Scene, mesh) -> float:
    """The facet sum in the inertial frame N, every vertex rotated (the formula before the
    body-frame facets were kept): the float64 reference of the disc's flux."""
    import math

    from renderer.radiometry import solar_irradiance_W_m2_nm

    nuc = scene.comet.nucleus
    tri = mesh.vertices_P_km[mesh.faces] @ nuc.dcm_PN
    centre = tri.mean(axis=1)
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area2 = np.linalg.norm(cross, axis=1)
    nrm = cross / area2[:, None]
    nrm *= np.sign(np.sum(nrm * centre, axis=1))[:, None]
    to_cam = scene.pose.r_C - centre
    dist = np.linalg.norm(to_cam, axis=1)
    e = to_cam / dist[:, None]
    s = scene.sun.s_hat
    mu0, mu = nrm @ s, np.sum(nrm * e, axis=1)
    lit = (mu0 > 0) & (mu > 0)
    f = 10.0 ** (-0.4 * nuc.phase_coeff_mag_deg * np.degrees(np.arccos(np.clip(e @ s, -1, 1))))
    ls = 2.0 * np.where(lit, mu0 / np.where(lit, mu0 + mu, 1.0), 0.0)
    i_f = nuc.albedo * f * ls
    rad = np.where(lit, i_f, 0.0) * solar_irradiance_W_m2_nm(scene.sun.r_h_au) / math.pi
    return float(np.sum(rad * 0.5 * area2 * np.where(lit, mu, 0.0) / (dist * dist)))


def test_disc_flux_from_body_frame_facets() -> None:
    """Validation Test Description: the flux-equivalent disc that a skipped mesh costs
    (renderer.gl.frame.disc_irradiance_W_m2_nm, facets kept in the body frame, the camera
    and Sun turned into it) equals the facet sum in the inertial frame to 1e-13 relative,
    for the 67P-like mesh seen from 40 directions at 30–10⁵ km, the nucleus turned."""
    from scipy.spatial.transform import Rotation

    from renderer.gl.frame import _finest_mesh, disc_irradiance_W_m2_nm

    scene = _scene()
    rng = np.random.default_rng(3)
    for k in range(40):
        q = Rotation.random(random_state=k).as_quat()
        nuc = dataclasses.replace(scene.comet.nucleus, q_PN=tuple(float(c) for c in q))
        r = rng.normal(size=3)
        r *= 10 ** rng.uniform(1.5, 5) / np.linalg.norm(r)
        s = dataclasses.replace(scene, pose=CameraPose.looking_at(tuple(r)),
                                comet=dataclasses.replace(scene.comet, nucleus=nuc))
        mesh = _finest_mesh(nuc, 5)
        ref = _disc_irradiance_world(s, mesh)
        assert ref > 0
        assert abs(disc_irradiance_W_m2_nm(s, mesh) / ref - 1) < 1e-13, k
