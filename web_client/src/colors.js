// Colours shared by the two views: constraint pair i has the same colour in both, and the F heat
// map's ramp (blue = small F, near the constraints; red = large), as in the paper's Fig. 7c.

const PAIR_COLORS = ['#ff4d6d', '#4dabf7', '#51cf66', '#fcc419', '#cc5de8', '#ff922b', '#22b8cf', '#94d82d', '#f06595',
                     '#748ffc', '#20c997', '#ffd43b'];

export function pairColor(index) {
  return PAIR_COLORS[((index % PAIR_COLORS.length) + PAIR_COLORS.length) % PAIR_COLORS.length];
}

// A perceptually ordered ramp (blue -> cyan -> green -> yellow -> red), t in [0, 1] -> [r, g, b] in [0, 1].
const STOPS = [
  [0.0, [0.19, 0.23, 0.78]],
  [0.25, [0.13, 0.62, 0.93]],
  [0.5, [0.30, 0.80, 0.40]],
  [0.75, [0.98, 0.80, 0.20]],
  [1.0, [0.86, 0.18, 0.15]],
];

export function heatColor(t) {
  const x = Math.min(1, Math.max(0, t));
  for (let i = 1; i < STOPS.length; i++) {
    const [t1, c1] = STOPS[i];
    if (x <= t1) {
      const [t0, c0] = STOPS[i - 1];
      const u = (x - t0) / (t1 - t0);
      return [0, 1, 2].map((k) => c0[k] + (c1[k] - c0[k]) * u);
    }
  }
  return STOPS[STOPS.length - 1][1];
}
