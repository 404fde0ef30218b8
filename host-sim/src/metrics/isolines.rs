//! Isolines of the quorum map: per tau, the G where the map crosses a level, by linear interpolation in G.

/// G (as a fraction) where `q` (the map along ascending `g_percents`, one tau) first reaches `level` from below.
///
/// Rule: the first index j >= 1 with `q[j] >= level` and `q[j - 1] < level`, interpolated linearly between
/// `G[j - 1]` and `G[j]`. None when the map is already at or above the level at the smallest G (the crossing lies
/// below the sampled range), never reaches it, or the lengths differ. Later re-crossings (a map that dips again)
/// are ignored: the isoline is where the map first enters the region.
pub fn crossing(g_percents: &[u8], q: &[f64], level: f64) -> Option<f64> {
    if g_percents.len() != q.len() || q.is_empty() || q[0] >= level {
        return None;
    }
    (1..q.len())
        .find(|&j| q[j] >= level && q[j - 1] < level)
        .map(|j| {
            let (g0, g1) = (
                f64::from(g_percents[j - 1]) / 100.0,
                f64::from(g_percents[j]) / 100.0,
            );
            let (q0, q1) = (q[j - 1], q[j]);
            g0 + (level - q0) / (q1 - q0) * (g1 - g0)
        })
}
