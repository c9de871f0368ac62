// gonio dashboard charts, drawn on <canvas> with no library: the hemisphere map of the
// camera directions ωo for one light angle θi, and the in-plane BRDF slices (log scale, ±1σ).
// Each canvas gets data-* attributes with what it shows (tests read them).
"use strict";

window.GonioCharts = (() => {
  const RAD = Math.PI / 180;
  const PALETTE = ["#0969da", "#cf222e", "#1a7f37", "#8250df", "#bc4c00", "#1b7c83", "#bf3989", "#6e7781"];

  /** Unit vector of a direction given by polar θ and azimuth φ in degrees (θ may be negative). */
  function vec(thetaDeg, phiDeg) {
    const t = thetaDeg * RAD, p = phiDeg * RAD;
    return [Math.sin(t) * Math.cos(p), Math.sin(t) * Math.sin(p), Math.cos(t)];
  }

  /** The rule of `chart::slices` (in_plane_geometry): |θi|, signed θo (positive on the specular
   * side, across the normal from the light) and whether the pose lies in the plane of incidence. */
  function inPlane(pose) {
    const wi = vec(pose.theta_i_deg, pose.phi_i_deg), wo = vec(pose.theta_o_deg, pose.phi_o_deg);
    const ti = Math.acos(Math.max(-1, Math.min(1, wi[2]))) / RAD;
    const to = Math.acos(Math.max(-1, Math.min(1, wo[2]))) / RAD;
    const hi = Math.hypot(wi[0], wi[1]), ho = Math.hypot(wo[0], wo[1]);
    if (hi < 1e-9 || ho < 1e-9) return { ti, signed: to, inPlane: true };
    const cos = (wi[0] * wo[0] + wi[1] * wo[1]) / (hi * ho);
    const sin = (wi[0] * wo[1] - wi[1] * wo[0]) / (hi * ho);
    return { ti, signed: cos < 0 ? to : -to, inPlane: Math.abs(sin) <= Math.sin(0.5 * RAD) };
  }

  function clear(c) {
    const g = c.getContext("2d");
    g.clearRect(0, 0, c.width, c.height);
    g.font = "12px system-ui, sans-serif";
    return g;
  }

  /** Where a direction lands on the map: radius ∝ θ, angle = φ (x to the right = φ 0°). */
  function mapXY(c, thetaDeg, phiDeg) {
    const v = vec(thetaDeg, phiDeg), R = c.width / 2 - 16;
    const theta = Math.acos(Math.max(-1, Math.min(1, v[2]))) / RAD;
    const a = Math.atan2(v[1], v[0]), r = (R * theta) / 90;
    return [c.width / 2 + r * Math.cos(a), c.height / 2 - r * Math.sin(a)];
  }

  /**
   * The hemisphere map: rings every 30° of θo, the plan's poses at `thetaI` as done (filled),
   * to do (hollow) or rejected (×), and the light's direction (★).
   * plan = {poses: [Pose], rejected: [{pose}]}, done = Set of plan indices.
   */
  function hemisphere(c, plan, done, thetaI) {
    const g = clear(c), cx = c.width / 2, cy = c.height / 2, R = c.width / 2 - 16;
    g.strokeStyle = "#d5dbe1";
    g.fillStyle = "#5f6b76";
    for (const t of [30, 60, 90]) {
      g.beginPath();
      g.arc(cx, cy, (R * t) / 90, 0, 2 * Math.PI);
      g.stroke();
      g.fillText(`${t}°`, cx + (R * t) / 90 - 22, cy - 3);
    }
    g.beginPath();
    g.moveTo(cx - R, cy); g.lineTo(cx + R, cy); g.moveTo(cx, cy - R); g.lineTo(cx, cy + R);
    g.stroke();
    g.fillText("φ 0°", cx + R - 26, cy + 14);
    const counts = { done: 0, todo: 0, rejected: 0 };
    if (plan && thetaI !== null) {
      const near = (p) => Math.abs(p.theta_i_deg - thetaI) < 0.25;
      plan.poses.forEach((p, i) => {
        if (!near(p)) return;
        const [x, y] = mapXY(c, p.theta_o_deg, p.phi_o_deg);
        g.beginPath();
        g.arc(x, y, 4.5, 0, 2 * Math.PI);
        if (done.has(i)) {
          counts.done++;
          g.fillStyle = "#1a7f37";
          g.fill();
        } else {
          counts.todo++;
          g.strokeStyle = "#6e7781";
          g.stroke();
        }
      });
      g.strokeStyle = "#c21c1c";
      for (const r of plan.rejected) {
        if (!near(r.pose)) continue;
        counts.rejected++;
        const [x, y] = mapXY(c, r.pose.theta_o_deg, r.pose.phi_o_deg);
        g.beginPath();
        g.moveTo(x - 4, y - 4); g.lineTo(x + 4, y + 4); g.moveTo(x + 4, y - 4); g.lineTo(x - 4, y + 4);
        g.stroke();
      }
      const [lx, ly] = mapXY(c, thetaI, 0);
      g.fillStyle = "#d4a000";
      g.font = "18px system-ui, sans-serif";
      g.fillText("★", lx - 7, ly + 6);
    }
    Object.assign(c.dataset, { done: counts.done, todo: counts.todo, rejected: counts.rejected, thetaI: thetaI ?? "" });
    return counts;
  }

  /** The in-plane slices of `samples` (sample events), one series per θi (0.5° bins). */
  function slices(c, samples) {
    const series = new Map();
    for (const s of samples) {
      const nom = inPlane(s.nominal);
      if (!nom.inPlane) continue;
      const x = inPlane(s.measured).signed;
      const f = (s.brdf[0] + s.brdf[1] + s.brdf[2]) / 3;
      const sd = Math.hypot(s.std[0], s.std[1], s.std[2]) / 3;
      if (!(f > 0) || !Number.isFinite(f)) continue;
      const key = Math.round(nom.ti * 2) / 2;
      if (!series.has(key)) series.set(key, []);
      series.get(key).push({ x, f, sd });
    }
    const g = clear(c), W = c.width, H = c.height, L = 52, B = 30, T = 10, Rm = 10;
    let lo = Infinity, hi = -Infinity, points = 0;
    for (const pts of series.values()) {
      for (const p of pts) {
        lo = Math.min(lo, Math.log10(Math.max(p.f - p.sd, p.f / 10)));
        hi = Math.max(hi, Math.log10(p.f + p.sd));
        points++;
      }
    }
    if (!points) { lo = -2; hi = 1; }
    lo = Math.floor(lo); hi = Math.max(Math.ceil(hi), lo + 1);
    const X = (x) => L + ((x + 90) / 180) * (W - L - Rm);
    const Y = (v) => H - B - ((Math.log10(v) - lo) / (hi - lo)) * (H - B - T);
    g.strokeStyle = "#d5dbe1";
    g.fillStyle = "#5f6b76";
    for (let e = lo; e <= hi; e++) {
      const y = Y(10 ** e);
      g.beginPath(); g.moveTo(L, y); g.lineTo(W - Rm, y); g.stroke();
      g.fillText(`1e${e}`, 6, y + 4);
    }
    for (let x = -90; x <= 90; x += 30) {
      const px = X(x);
      g.beginPath(); g.moveTo(px, T); g.lineTo(px, H - B); g.stroke();
      g.fillText(`${x}°`, px - 10, H - B + 14);
    }
    g.fillText("signed θo", W / 2 - 24, H - 3);
    let k = 0;
    for (const [ti, pts] of [...series.entries()].sort((a, b) => a[0] - b[0])) {
      const col = PALETTE[k++ % PALETTE.length];
      pts.sort((a, b) => a.x - b.x);
      g.strokeStyle = col;
      g.fillStyle = col;
      g.beginPath();
      pts.forEach((p, i) => (i ? g.lineTo(X(p.x), Y(p.f)) : g.moveTo(X(p.x), Y(p.f))));
      g.stroke();
      for (const p of pts) {
        const y0 = Y(Math.max(p.f - p.sd, 10 ** lo)), y1 = Y(p.f + p.sd);
        g.beginPath(); g.moveTo(X(p.x), y0); g.lineTo(X(p.x), y1); g.stroke();
        g.beginPath(); g.arc(X(p.x), Y(p.f), 3, 0, 2 * Math.PI); g.fill();
      }
      g.fillText(`θi ${ti}°`, W - Rm - 60, T + 12 * k);
    }
    Object.assign(c.dataset, { points, series: series.size });
    return points;
  }

  return { hemisphere, slices, inPlane };
})();
