"""The link laws' codes: the one table that the structure model (host) and the force kernel share.

Plain integers and no Warp import, so that building a structure does not load Warp; the kernels
read them as compile-time constants.
  LAW_EXPONENTIAL: tension = kappa (exp(eta (L/R - 1)) - 1) for L > R, else 0;
  LAW_LINEAR:      tension = kappa (L/R - 1).
"""

LAW_EXPONENTIAL = 0
LAW_LINEAR = 1
LAW_NAMES = {LAW_EXPONENTIAL: "exponential", LAW_LINEAR: "linear"}
