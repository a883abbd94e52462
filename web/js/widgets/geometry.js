/** Small geometry for the console: the uncertainty ellipse of a pose covariance. */

// 95 % of a 2-D Gaussian lies inside k sigma, k^2 = chi-square(2 dof, 0.95) = 5.991
const K95 = Math.sqrt(5.991);

/**
 * The 95 % ellipse of the x, y block of a ROS 6x6 row-major pose covariance [m^2]:
 * half axes a >= b [m] and the angle of a from east [rad], or null if the block is not a
 * covariance (absent, negative, not finite).
 * @param {number[]} cov
 */
export function ellipseOf(cov) {
  const [sxx, sxy, syy] = [Number(cov?.[0]), Number(cov?.[1]), Number(cov?.[7])];
  if (![sxx, sxy, syy].every(Number.isFinite) || sxx < 0 || syy < 0) return null;
  // eigenvalues of [[sxx, sxy], [sxy, syy]]
  const mean = (sxx + syy) / 2;
  const spread = Math.hypot((sxx - syy) / 2, sxy);
  const l1 = mean + spread;
  const l2 = Math.max(0, mean - spread);
  return { a: K95 * Math.sqrt(l1), b: K95 * Math.sqrt(l2), angle: 0.5 * Math.atan2(2 * sxy, sxx - syy) };
}
