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


UNITS = ("s", "m", "mps", "mps2", "rad", "radps", "radps2", "deg", "degps", "degps2", "N",
         "J", "px")
"""The unit suffixes of column names (a name without one is a ratio or a label)."""
IN_DEGREES = {"rad": "deg", "radps": "degps", "radps2": "degps2"}


def output_name(name: str) -> tuple[str, bool]:
    """A column's name as the files write it, and whether its values turn from radians into
    degrees: angles in degrees (``knee_angle_rad`` → ``knee_angle_deg``), and an sd named
    ``<quantity>_sd_<unit>`` (``com_y_m_sd`` → ``com_y_sd_m``, as in ``summary.json``)."""
    base, sd = (name[:-3], True) if name.endswith("_sd") else (name, False)
    quantity, _, unit = base.rpartition("_")
    if not quantity or unit not in UNITS or quantity.endswith("_per"):   # (N m per rad)
        quantity, unit = base, ""
    turned = unit in IN_DEGREES
    unit = IN_DEGREES.get(unit, unit)
    return quantity + ("_sd" if sd else "") + (f"_{unit}" if unit else ""), turned


def in_output_units(table):
    """A per-frame table as the files write it (:func:`output_name`: angles in degrees, one
    naming rule for sds)."""
    import numpy as np

    out = {}
    for name in table.columns:
        new, turned = output_name(name)
        out[new] = np.degrees(table[name]) if turned else table[name]
    return type(table)(out)


def on_video_clock(table, offset: int, fps: float):
    """A per-frame table (``frame``, ``t_s``) with frames and times counted from the video's
    first frame instead of the first frame analysed (``offset``)."""
    if not offset:
        return table
    return table.assign(**{FRAME: table[FRAME] + offset, T: table[T] + offset / fps})
