"""One marker at a time, on patches drawn with exact coverage: the centre against the truth.

Each patch is a disc marker at a random sub-pixel position on a background, with the scene's
structure around it — links of a given level and width running into it, a backing disc, a
bright ground line through it — optionally smeared by the exposure (the mean of the patch
drawn at 41 points along the smear) and with Gaussian noise.
"""

import dataclasses
import math

import cv2
import numpy as np
import pytest

from pipeline.markers import centre as mk
from pipeline.synthetic.footage import PATCH_SIZE as SIZE, half_plane, marker_patch as patch


def centres(n, rng):
    return [(SIZE / 2 + rng.uniform(-0.5, 0.5), SIZE / 2 + rng.uniform(-0.5, 0.5))
            for _ in range(n)]


def rms(errors):
    return float(np.sqrt(np.mean(np.square(errors))))


@pytest.mark.parametrize("link", [60.0, 100.0, 166.0])       # darker, equal, half-way up
@pytest.mark.parametrize("r", [4.0, 6.0, 12.0])
def test_edges_are_not_pulled_by_links(link, r):
    """Links from darker than the background to half-way to the marker's level, 0.3–0.7
    diameters wide, running into a still marker: RMS ≤ 0.04 px."""
    rng = np.random.default_rng(int(link + r))
    errors = []
    for cx, cy in centres(30, rng):
        width = rng.uniform(0.3, 0.7) * 2 * r
        img, _ = patch(cx, cy, r=r, rng=rng, link=link, link_width=width)
        c = mk.edge_centre(img, cx + 0.3, cy - 0.2, radius=r, polarity=1, noise=1.0)
        assert c is not None
        errors.append(math.hypot(c.x - cx, c.y - cy))
    assert rms(errors) <= 0.04


def test_edges_have_no_pixel_locking():
    """The error hardly follows where the centre falls between pixels: over a 10×10 grid of
    sub-pixel positions the mean error in each of ten bins of the x fraction stays within
    the markers' systematic floor, ``MARKER_FLOOR_PX`` (noise-free, on bright links: the
    rays beside the links, which are dropped, change with the position)."""
    rng = np.random.default_rng(5)
    frac, err = [], []
    for fx in np.linspace(0.0, 0.9, 10):
        for fy in np.linspace(0.0, 0.9, 10):
            cx, cy = SIZE / 2 + fx, SIZE / 2 + fy
            img, _ = patch(cx, cy, r=6.0, rng=rng, link=166.0, link_width=5.0, noise=0.0)
            c = mk.edge_centre(img, cx + 0.2, cy, radius=6.0, polarity=1, noise=0.5)
            frac.append(fx)
            err.append(c.x - cx)
    frac, err = np.array(frac), np.array(err)
    assert max(abs(err[frac == f].mean()) for f in np.unique(frac)) <= mk.MARKER_FLOOR_PX


@pytest.mark.parametrize("kind", ["backing", "narrow backing", "line"])
def test_a_backing_disc_and_a_ground_line_do_not_pull_the_edges(kind):
    """A backing disc twice the marker's size, one only 1.6 times it (its outer edge 2.4 px
    beyond the marker's, where the surround is read), a bright ground line through the
    marker: RMS ≤ 0.03 px, measured from a rough guess of the radius as the robot search
    does."""
    rng = np.random.default_rng(6)
    r = 4.0 if kind == "narrow backing" else 6.0
    kw = {"backing": dict(backing=12.0), "narrow backing": dict(backing=6.4),
          "line": dict(line=(170.0, 4.0))}[kind]
    errors = []
    for cx, cy in centres(30, rng):
        img, _ = patch(cx, cy, r=r, rng=rng, link=60.0, link_width=0.8 * r, **kw)
        c = mk.edge_centre(img, cx - 0.2, cy + 0.3, radius=1.2 * r, polarity=1, noise=1.0)
        errors.append(math.hypot(c.x - cx, c.y - cy))
    assert rms(errors) <= 0.03


@pytest.mark.slow
@pytest.mark.parametrize("smear_radii", [0.75, 1.5, 2.5])
def test_smeared_markers_on_bright_links(smear_radii):
    """Smeared by up to 2.5 radii into bright links (where edges are pulled by a tenth of a
    pixel and more): :func:`~pipeline.markers.centre.measure_marker` takes the layer model, RMS ≤
    0.05 px; the smear length it fits is the true one within 5 %."""
    rng = np.random.default_rng(int(10 * smear_radii))
    r, errors, lengths = 6.0, [], []
    for cx, cy in centres(20, rng):
        angle = rng.uniform(0, 2 * math.pi)
        b = smear_radii * r
        smear = (b * math.cos(angle), b * math.sin(angle))
        img, dirs = patch(cx, cy, r=r, rng=rng, link=166.0, link_width=r, smear=smear,
                          noise=2.0)
        look = mk.MarkerLook(r, 1, 133.0, (r, r), None)
        c = mk.measure_marker(img, cx + 0.3, cy - 0.3, look=look, noise=2.0, smear=smear,
                              links=dirs)
        assert c is not None and c.edges == 0               # the layer model measured it
        errors.append(math.hypot(c.x - cx, c.y - cy))
        lengths.append(c.smear_px / b)
    assert rms(errors) <= 0.05
    assert np.median(lengths) == pytest.approx(1.0, abs=0.05)


@pytest.mark.slow
def test_smeared_markers_on_a_backing_disc_keep_their_edges():
    """On a backing disc the edges stay exact while the smeared marker stays on the disc,
    and :func:`~pipeline.markers.centre.measure_marker` keeps them (a body beside the marker,
    which the layer model does not know, then cannot pull it)."""
    rng = np.random.default_rng(11)
    errors = []
    for cx, cy in centres(20, rng):
        smear = (0.0, -6.0)                                     # a radius, upwards
        img, dirs = patch(cx, cy, r=6.0, rng=rng, link=60.0, link_width=5.0, backing=12.0,
                          smear=smear)
        look = mk.MarkerLook(6.0, 1, 203.0, (5.0, 5.0), 12.0)
        c = mk.measure_marker(img, cx, cy + 0.2, look=look, noise=1.0, smear=smear, links=dirs)
        assert c.edges > 0
        errors.append(math.hypot(c.x - cx, c.y - cy))
    assert rms(errors) <= 0.03


@pytest.mark.parametrize("motion_deg", [90.0, 60.0, 0.0, 200.0])
@pytest.mark.parametrize("normal_deg", [90.0, 75.0])
@pytest.mark.parametrize("smear", [0.0, 6.0])
def test_the_body_layer_is_the_exposure_average_of_its_coverage(motion_deg, normal_deg, smear):
    """The layer model's weight of a half-plane body part (6 px from the centre), against its
    exact coverage averaged over 201 points of the smear: within 0.003 on average; at most
    1/8 anywhere (where the motion runs along the edge, the model's four samples across each
    pixel box show)."""
    from pipeline.markers import layers

    x, y = 48.3, 47.6
    e = np.array([math.cos(math.radians(motion_deg)), math.sin(math.radians(motion_deg))])
    yy, xx = np.mgrid[30:70, 30:70].astype(float)
    px, py = xx.ravel(), yy.ravel()
    normal = math.radians(normal_deg)
    out = np.zeros((len(px), 2))
    layers._weights(px, py, x, y, e[0], e[1], smear, 0.5, 0.0, np.zeros((0, 2)), np.zeros(0),
                    np.array([[math.cos(normal), math.sin(normal), 6.0]]), out)
    exact = np.mean([half_plane(x + s * smear * e[0], y + s * smear * e[1], normal, 6.0)
                     for s in np.linspace(-0.5, 0.5, 201)], axis=0)[30:70, 30:70].ravel()
    beside = np.hypot(px - x, py - y) > 2.0 + 0.5 * smear       # off the (0.5 px) disc
    error = np.abs(out[beside, 1] - exact[beside])
    assert error.mean() <= 0.003
    assert error.max() <= 0.125


@pytest.mark.parametrize("motion_deg, smear", [(0.0, 0.0), (35.0, 7.5), (250.0, 12.0)])
def test_the_layer_model_reads_the_pixels_near_the_smear_and_not_the_neighbours(motion_deg,
                                                                               smear):
    """The layer model's pixels: those within ``reach`` of the smear's segment, less those
    within another marker's clearance, against distances to 2001 points along the segment
    (a pixel within 0.01 px of either boundary may go either way); their values and frame
    coordinates are the crop's."""
    from pipeline.markers import layers

    rng = np.random.default_rng(int(motion_deg))
    img = rng.uniform(0.0, 255.0, (41, 45)).astype(np.float32)
    ox, oy, x, y, reach = 21.3, 19.8, 310.3, 205.8, 9.0     # the crop's (ox, oy) is (x, y)
    e = np.array([math.cos(math.radians(motion_deg)), math.sin(math.radians(motion_deg))])
    others = np.array([[x + 8.0, y - 3.0, 4.5], [x - 15.0, y + 2.0, 6.0]])
    px, py, z = layers.window_pixels(img, ox, oy, x, y, e[0], e[1], smear, reach, others)
    rows, cols = np.mgrid[0:img.shape[0], 0:img.shape[1]]
    qx, qy = (cols - ox + x).ravel(), (rows - oy + y).ravel()
    along = np.linspace(-0.5, 0.5, 2001) * smear
    d = np.min(np.hypot(qx[:, None] - x - along * e[0], qy[:, None] - y - along * e[1]), axis=1)
    clear = np.min(np.hypot(qx[:, None] - others[:, 0], qy[:, None] - others[:, 1])
                   - others[:, 2], axis=1)
    surely_in = (d < reach - 0.01) & (clear > 0.01)
    surely_out = (d > reach + 0.01) | (clear < -0.01)
    picked = np.zeros(len(qx), bool)
    index = np.round(py - y + oy).astype(int) * img.shape[1] + np.round(px - x + ox).astype(int)
    picked[index] = True
    assert picked[surely_in].all() and not picked[surely_out].any()
    assert surely_in.sum() > 100 and surely_out.sum() > 100    # both sides are tested
    assert np.array_equal(z, img.ravel()[index].astype(np.float64))
    assert np.allclose(px, qx[index]) and np.allclose(py, qy[index])


@pytest.mark.parametrize("free", [2, 3])
def test_the_layer_models_gauss_newton_finds_the_centre_of_its_own_model(free):
    """Pixels made by the layer model itself (a marker 6 px in radius smeared 5 px at 30°,
    two links, a sloping ground): Gauss–Newton from 0.4 px off finds the centre within 0.001
    px (and, with the smear's length free, the length within 0.005 px), its residuals under
    0.05 grey levels; allowed to wander only 0.1 px from its start, it reports that it wandered."""
    from pipeline.markers import layers

    truth, length, e = (40.2, 39.7), 5.0, np.array([math.cos(0.5236), math.sin(0.5236)])
    yy, xx = np.mgrid[24:57, 24:57].astype(float)
    px, py = xx.ravel(), yy.ravel()
    ground = np.stack([np.ones_like(px), (px - 40.0) / 10.0, (py - 40.0) / 10.0])
    dirs = np.array([[math.cos(3.5), math.sin(3.5)], [math.cos(5.9), math.sin(5.9)]])
    widths, edges = np.array([3.0, 3.0]), np.zeros((0, 3))
    w = np.zeros((len(px), 3))
    layers._weights(px, py, *truth, e[0], e[1], length, 6.0, 0.0, dirs, widths, edges, w)
    z = (1.0 - w.sum(axis=1)) * (ground.T @ [90.0, 6.0, -4.0]) + w @ [230.0, 150.0, 140.0]
    start = np.array([truth[0] + 0.3, truth[1] - 0.25, length if free == 2 else 4.0])
    p = start.copy()
    ok, res, _ = layers.gauss_newton(px, py, z, ground, p, free, 8, start[0], start[1], 2.0,
                                     e[0], e[1], 6.0, 0.0, dirs, widths, edges)
    assert ok
    assert math.hypot(p[0] - truth[0], p[1] - truth[1]) <= 1e-3
    assert abs(p[2] - length) <= 5e-3
    assert np.sqrt(np.mean(res ** 2)) <= 0.05       # grey levels, of a 140-level contrast
    p = start.copy()                    # the centre is 0.39 px away: further than 0.1 px
    ok, *_ = layers.gauss_newton(px, py, z, ground, p, free, 8, start[0], start[1], 0.1,
                                 e[0], e[1], 6.0, 0.0, dirs, widths, edges)
    assert not ok


BODIES = {"casing": (175.0, 2.0), "plate": (130.0, 1.3)}   # level, edge distance in radii


@pytest.mark.parametrize("kind", sorted(BODIES))
def test_a_body_edge_beside_a_still_marker_is_found(kind):
    """A straight-edged body part beside the marker, away from its links (a bright casing two
    radii from the centre, a faint foot plate just beyond the marker's edge): the still
    marker's look holds the edge, its direction within 2° and its distance within 0.2 px."""
    rng = np.random.default_rng(20 + len(kind))
    r, (level, dist) = 4.5, BODIES[kind]
    for cx, cy in centres(5, rng):
        img, dirs = patch(cx, cy, r=r, rng=rng, link=60.0, link_width=0.6 * r,
                          body=(level, 90.0, dist * r, True), noise=1.5)
        got = mk.marker_look(img, cx + 0.2, cy - 0.3, polarity=1, noise=1.5, radius_px=r,
                             links=dirs, body_edge=True)
        (mx, my, d), = got.look.body_edges
        assert abs(math.degrees(math.atan2(my, mx)) - 90.0) <= 2.0
        assert d == pytest.approx(dist * r, abs=0.2)


@pytest.mark.slow
@pytest.mark.parametrize("kind", sorted(BODIES))
@pytest.mark.parametrize("moves", [True, False])
def test_a_smeared_marker_beside_a_body_edge(kind, moves):
    """Smeared by 1.5 diameters towards a body part: with the edge found on the still frame
    and weighed against the model without it, RMS ≤ 0.05 px, whether the part moves with the
    marker (a casing: the layer model draws it smeared too, where without it the centre is
    pulled by more than 0.1 px) or stays (the ground, known from the scene without the robot:
    the edge is then left out). The verdicts' median is what the tracker settles on."""
    rng = np.random.default_rng(30 + len(kind) + moves)
    r, (level, dist) = 4.5, BODIES[kind]
    body = (level, 90.0, dist * r, moves)
    still, dirs = patch(SIZE / 2, SIZE / 2, r=r, rng=rng, link=60.0, link_width=0.6 * r,
                        body=(level, 90.0, dist * r, True), noise=1.5)
    look = mk.marker_look(still, SIZE / 2, SIZE / 2, polarity=1, noise=1.5, radius_px=r,
                          links=dirs, body_edge=True).look
    assert look.body_edges
    bare = dataclasses.replace(look, body_edges=())
    errors, pulled, verdicts = [], [], []
    for cx, cy in centres(15, rng):
        smear = (0.0, 3.0 * r)
        img, _ = patch(cx, cy, r=r, rng=rng, link=60.0, link_width=0.6 * r, body=body,
                       smear=smear, noise=1.5)
        scene, _ = patch(cx, cy, r=r, rng=rng, body=body, noise=0.0, parts=False)
        ground = None if moves else scene.astype(np.float32)
        for lk, out in ((look, errors), (bare, pulled)):
            c = mk.measure_marker(img, cx + 0.3, cy - 0.3, look=lk, noise=1.5, smear=smear,
                                  links=dirs, background=ground, fit_smear=False,
                                  compare_edges=True)
            out.append(math.hypot(c.x - cx, c.y - cy))
            if lk is look:
                verdicts.append(c.edge_ratio)
    assert rms(errors) <= 0.05
    kept = np.median(verdicts) <= 1.0 - mk.BODY_EDGE_GAIN
    assert kept == moves
    if moves:
        assert rms(pulled) > 0.1


def test_a_marker_cut_by_the_image_edge_is_not_measured():
    rng = np.random.default_rng(12)
    img, _ = patch(SIZE / 2, SIZE / 2, r=6.0, rng=rng)
    reach = mk.edge_reach_px(6.0)
    assert 6.0 + 1.5 < reach < 6.0 + 8.0                  # the edge, its surround, smoothing
    inside = int(math.ceil(SIZE / 2 - reach))             # the disc's surround just inside
    assert mk.edge_centre(img[inside:], SIZE / 2, SIZE / 2 - inside, radius=6.0,
                          polarity=1) is not None
    cut = img[SIZE // 2 - 3:]                             # the disc itself cut
    assert mk.edge_centre(cut, SIZE / 2, 3.0, radius=6.0, polarity=1) is None
    assert not mk.in_view(cut.shape, SIZE / 2, 3.0, reach)


def test_spatial_noise_of_one_frame():
    """σ from one frame's fine structure, on a textured, shaded background with markers:
    within 10 % of the noise added."""
    rng = np.random.default_rng(13)
    h, w = 480, 640
    yy, xx = np.mgrid[0:h, 0:w]
    texture = cv2.GaussianBlur(rng.normal(0, 12, (h, w)).astype(np.float32), (0, 0), 6) * 4
    base = 90 + 40 * (xx / w) + texture
    for x, y in rng.uniform(50, 400, (8, 2)):
        cv2.circle(base, (int(x), int(y)), 7, 230, -1, cv2.LINE_AA)
    for sigma in (1.0, 2.0, 4.0):
        frame = np.clip(np.rint(base + rng.normal(0, sigma, base.shape)), 0, 255).astype(np.uint8)
        assert mk.spatial_noise(frame) == pytest.approx(sigma, rel=0.1)


def blurred_patch(cx, cy, sigma, rng, **kw):
    """:func:`marker_patch` drawn without noise, blurred by a Gaussian of ``sigma`` px (a
    projection of colour upsampled from 4:2:0 chroma, soft optics), then given noise of 1."""
    img, dirs = patch(cx, cy, rng=rng, noise=0.0, **kw)
    if sigma:
        img = cv2.GaussianBlur(img.astype(np.float32), (0, 0), sigma)
    return np.clip(np.rint(img + rng.normal(0.0, 1.0, img.shape)), 0, 255).astype(np.uint8), dirs


@pytest.mark.parametrize("sigma", [1.0, 1.5, 2.0])
def test_the_blur_of_a_markers_edge_is_measured(sigma):
    """:func:`~pipeline.markers.centre.edge_blur_px` on 6 px markers with links: a sharp
    edge's σ at most ``HALO_PX / HALO_SIGMAS`` (its surround is read where it always was);
    the same marker blurred by a Gaussian, within 10 % of that σ and the blur's added in
    quadrature."""
    rng = np.random.default_rng(int(10 * sigma) + 40)
    for cx, cy in centres(10, rng):
        blurs = []
        for s in (0.0, sigma):
            img, _ = blurred_patch(cx, cy, s, rng, r=6.0, link=60.0, link_width=6.0)
            c = mk.edge_centre(img, cx + 0.3, cy - 0.2, radius=6.0, polarity=1, noise=1.0)
            blurs.append(mk.edge_blur_px(img, c, 1))
        sharp, blurred = blurs
        assert sharp <= mk.HALO_PX / mk.HALO_SIGMAS
        assert blurred == pytest.approx(math.hypot(sigma, sharp), rel=0.1)


@pytest.mark.parametrize("sigma", [1.5, 2.0])
def test_a_blurred_marker_keeps_its_size_and_gets_no_backing_disc(sigma):
    """A 6 px marker on links, blurred by σ 1.5–2 px: its look's radius within 0.5 px of
    the blurred disc's half-level radius (r − σ²/2r), no backing disc, the centre's RMS error
    ≤ 0.05 px (its surround read where the blur has settled: read 1.5 px beyond the edge,
    the radius came out 0.6–0.9 px small with a backing disc round every marker)."""
    rng = np.random.default_rng(int(10 * sigma) + 50)
    r, errors = 6.0, []
    for cx, cy in centres(15, rng):
        img, dirs = blurred_patch(cx, cy, sigma, rng, r=r, link=60.0, link_width=r)
        got = mk.marker_look(img, cx + 0.3, cy - 0.2, polarity=1, noise=1.0, radius_px=7.0,
                             links=dirs)
        assert got.look.backing_radius_px is None
        assert got.look.radius_px == pytest.approx(r - sigma**2 / (2 * r), abs=0.5)
        assert got.look.halo_px > mk.HALO_PX
        errors.append(math.hypot(got.centre.x - cx, got.centre.y - cy))
    assert rms(errors) <= 0.05


def test_a_marker_jerked_off_its_prediction_is_measured_where_it_is():
    """A marker whose velocity jumped (a foot pulled up by the legs' stop): smeared 3.5 px,
    but predicted 3 px short along its smear and smeared only 2.2 px. The layer model's
    Gauss–Newton goes on past its usual four steps while they still shrink and are large,
    and finds the centre within 0.15 px, RMS 0.08 px over 20 markers (stopped after four, it
    stops up to 0.25 px short, 0.14 px RMS)."""
    rng = np.random.default_rng(12)
    r, errors = 4.0, []
    for cx, cy in centres(20, rng):
        angle = rng.uniform(0, 2 * math.pi)
        u = np.array([math.cos(angle), math.sin(angle)])
        img, dirs = patch(cx, cy, r=r, rng=rng, link=80.0, link_width=r, smear=tuple(3.5 * u),
                          noise=2.0)
        look = mk.MarkerLook(r, 1, 133.0, (r, r), None)
        start = np.array([cx, cy]) - 3.0 * u
        c = mk.smear_centre(img, *start, look=look, smear=tuple(2.2 * u), links=dirs,
                            fit_smear=False)
        assert c is not None
        errors.append(math.hypot(c.x - cx, c.y - cy))
    assert max(errors) <= 0.15 and rms(errors) <= 0.08


def test_the_rough_circle_leaves_out_an_object_touching_the_marker():
    """Edges along 32 rays of a circle (radius 8 px, centre 0.4, −0.3 px off the rays' origin,
    0.05 px of scatter), an eighth of them found 2–4 px out on a cable touching the marker:
    the robust circle is the marker's within 0.05 px, where least squares on every edge is
    more than 0.3 px off; fewer than 6 rays fit no circle."""
    from pipeline.markers import rays

    rng = np.random.default_rng(3)
    phi = np.linspace(0.0, 2 * np.pi, 32, endpoint=False)
    cos, sin = np.cos(phi), np.sin(phi)
    edge = 8.0 + 0.4 * cos - 0.3 * sin + rng.normal(0.0, 0.05, 32)
    edge[:4] += rng.uniform(2.0, 4.0, 4)
    ok, radius, dx, dy = rays.robust_circle(cos, sin, edge)
    assert ok
    assert abs(radius - 8.0) < 0.05 and math.hypot(dx - 0.4, dy + 0.3) < 0.05
    plain = np.linalg.lstsq(np.stack([np.ones(32), cos, sin], axis=1), edge, rcond=None)[0]
    assert math.hypot(plain[1] - 0.4, plain[2] + 0.3) > 0.3
    assert not rays.robust_circle(cos[:5], sin[:5], edge[:5])[0]
