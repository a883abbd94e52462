/**
 * The one-way light time between Earth and Mars on a date, from the two planets' mean
 * orbital elements (Standish, "Keplerian elements for approximate positions of the major
 * planets", JPL, valid 1800-2050: a few thousandths of an AU, well under a second of light).
 * Pure functions.
 */

const AU_LIGHT_S = 499.004784; // light seconds per astronomical unit
const DEG = Math.PI / 180;

/** [value at J2000, change per Julian century] of a, e, I, L, long. perihelion, long. node. */
const ELEMENTS = {
  earth: [[1.00000261, 0.00000562], [0.01671123, -0.00004392], [-0.00001531, -0.01294668], [100.46457166, 35999.37244981], [102.93768193, 0.32327364], [0, 0]],
  mars: [[1.52371034, 0.00001847], [0.0933941, 0.00007882], [1.84969142, -0.00813131], [-4.55343205, 19140.30268499], [-23.94362959, 0.44441088], [49.55953891, -0.29257343]],
};

/** Julian centuries since J2000.0 (2000-01-01 12:00 TT, close enough to UTC here). @param {Date} date */
function centuries(date) {
  const julianDay = date.getTime() / 86400000 + 2440587.5;
  return (julianDay - 2451545.0) / 36525;
}

/**
 * Heliocentric ecliptic position [AU] of a planet.
 * @param {"earth" | "mars"} planet
 * @param {Date} date
 * @returns {[number, number, number]}
 */
export function position(planet, date) {
  const t = centuries(date);
  const [a, e, incl, meanLong, periLong, node] = ELEMENTS[planet].map(([v0, rate]) => v0 + rate * t);
  const omega = (periLong - node) * DEG; // argument of perihelion
  const bigOmega = node * DEG;
  const i = incl * DEG;
  const meanAnomaly = ((((meanLong - periLong) % 360) + 540) % 360 - 180) * DEG;
  let anomaly = meanAnomaly + e * Math.sin(meanAnomaly); // Kepler's equation, by Newton
  for (let k = 0; k < 10; k += 1) {
    anomaly -= (anomaly - e * Math.sin(anomaly) - meanAnomaly) / (1 - e * Math.cos(anomaly));
  }
  const x = a * (Math.cos(anomaly) - e);
  const y = a * Math.sqrt(1 - e * e) * Math.sin(anomaly);
  const [cw, sw, cO, sO, ci, si] = [Math.cos(omega), Math.sin(omega), Math.cos(bigOmega), Math.sin(bigOmega), Math.cos(i), Math.sin(i)];
  return [
    (cw * cO - sw * sO * ci) * x + (-sw * cO - cw * sO * ci) * y,
    (cw * sO + sw * cO * ci) * x + (-sw * sO + cw * cO * ci) * y,
    sw * si * x + cw * si * y,
  ];
}

/** Earth-Mars distance [AU] on `date`. @param {Date} date */
export function earthMarsDistanceAu(date) {
  const earth = position("earth", date);
  const mars = position("mars", date);
  return Math.hypot(mars[0] - earth[0], mars[1] - earth[1], mars[2] - earth[2]);
}

/** One-way light time Earth to Mars [s] on `date`. @param {Date} date */
export function marsLightTimeS(date) {
  return earthMarsDistanceAu(date) * AU_LIGHT_S;
}

/**
 * The delay presets of the mission form: one-way seconds.
 * @param {Date} today
 * @returns {Array<{id: string, label: string, seconds: number}>}
 */
export function delayPresets(today) {
  const marsToday = Math.round(marsLightTimeS(today));
  return [
    { id: "none", label: "None (0 s)", seconds: 0 },
    { id: "moon", label: "Moon (1.3 s)", seconds: 1.3 },
    { id: "mars-closest", label: "Mars at closest (3 min)", seconds: 180 },
    { id: "mars-today", label: `Mars today (${Math.floor(marsToday / 60)} min ${marsToday % 60} s)`, seconds: marsToday },
    { id: "mars-farthest", label: "Mars at farthest (22 min)", seconds: 1320 },
  ];
}
