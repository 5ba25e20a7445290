"""Small, heavily compressed markers: 6 px discs in a 640×400 clip at 320 px/m, H.264 at
CRF 32 (a clip of about 17 kB), rendered with exact truth: the take-off knee angle within 1°,
the CoM velocity within 1 %, the efficiency within 0.01, each within 3 reported sd."""

import warnings

import pytest

from pipeline.analysis import analyse_video
from pipeline.synthetic.clips import render_trial
from pipeline.synthetic.raster import Scene, Sensor, default_camera


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_six_pixel_markers_at_crf_32(tmp_path, demonstrator, seed):
    path = tmp_path / "small.mp4"
    truth = render_trial(demonstrator, path, camera=default_camera(640, 400,
                                                                   scale_px_per_m=320.0),
                         sensor=Sensor(exposure_s=0.7e-3, noise_sigma=2.0),
                         scene=Scene(marker_diameter_px=6.0, backing_ratio=0.0,
                                     link_width_ratio=0.6, ground="line"),
                         seed=seed, codec="x264", crf=32)
    assert path.stat().st_size < 40_000
    with warnings.catch_warnings():     # the fit cannot pin the spring from 6 px markers,
        warnings.filterwarnings("ignore", ".*the fit cannot pin the spring")   # and says so
        s = analyse_video(path, spec=demonstrator, fps=1000.0).summary.to_dict()
    to, tt = s["takeoff"], truth["takeoff"]
    dk = to["knee_angle_deg"] - tt["knee_angle_deg"]
    dv = to["com_vertical_velocity_mps"] - tt["com_vertical_velocity_mps"]
    de = s["efficiency"] - truth["efficiency"]
    assert abs(dk) <= 1.0 and abs(dk) <= 3 * to["knee_angle_sd_deg"]
    assert abs(dv / tt["com_vertical_velocity_mps"]) <= 0.01
    assert abs(dv) <= 3 * to["com_vertical_velocity_sd_mps"]
    assert abs(de) <= 0.01 and abs(de) <= 3 * s["efficiency_sd"]
