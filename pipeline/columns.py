"""Column names of the time-series DataFrames, defined once (SI units in the suffix)."""

T = "t_s"
FRAME = "frame"
MARKER = "marker"

# model and measured kinematics
KNEE_ANGLE = "knee_angle_rad"
KNEE_RATE = "knee_rate_radps"
KNEE_ACC = "knee_acc_radps2"
BODY_Y = "body_y_m"
FOOT_Y = "foot_y_m"
COM_X = "com_x_m"
COM_Y = "com_y_m"
COM_VY = "com_vy_mps"
COM_AY = "com_ay_mps2"
GRF = "grf_N"
STROKE = "stroke"

# energy breakdown (J)
GPE = "gpe_J"
EPE = "epe_J"
KE_X = "ke_x_J"
KE_Y_COM = "ke_y_com_J"
KE_Y_REL = "ke_y_rel_J"
KE_ROT = "ke_rot_J"
DISSIPATED = "dissipated_J"
TOTAL = "total_J"
ENERGY_COLUMNS = (GPE, EPE, KE_X, KE_Y_COM, KE_Y_REL, KE_ROT, DISSIPATED)

# image and world positions of a marker
X_PX = "x_px"
Y_PX = "y_px"
DETECTED = "detected"
QUALITY = "quality"

JOINTS = ("B", "A", "D", "F")
"""Joint markers: body (top), left knee, right knee, foot."""
B, A, D, F = range(4)
"""Each joint's index in :data:`JOINTS` (and in position arrays ``(n, 4, 2)``)."""


def on_video_clock(table, offset: int, fps: float):
    """A per-frame table (``frame``, ``t_s``) with frames and times counted from the video's
    first frame instead of the first frame analysed (``offset``)."""
    if not offset:
        return table
    return table.assign(**{FRAME: table[FRAME] + offset, T: table[T] + offset / fps})
