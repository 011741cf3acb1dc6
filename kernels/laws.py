"""The link laws' codes: the one table that the structure model (host) and the force kernel share.

Plain integers and no Warp import, so that building a structure does not load Warp; the kernels
read them as compile-time constants. L is a link's length, R its rest length:
  LAW_EXPONENTIAL: tension = kappa (exp(eta (L/R - 1)) - 1) for L > R, else 0  (kappa in dyn);
  LAW_LINEAR:      tension = kappa (L/R - 1)                                   (kappa in dyn);
  LAW_SPRING:      tension = kappa (L - R), R >= 0                              (kappa in dyn/cm):
                   IBAMR's default spring (force function 0), zero rest lengths included.
The device's tensions are ``forces.link_forces``; the host's twin is
``zfwarp.structure.model.link_tension``, and a test compares the two for every code here.
"""

LAW_EXPONENTIAL = 0
LAW_LINEAR = 1
LAW_SPRING = 2
LAW_NAMES = {LAW_EXPONENTIAL: "exponential", LAW_LINEAR: "linear", LAW_SPRING: "spring"}
