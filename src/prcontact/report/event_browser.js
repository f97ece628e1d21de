(function () {
  "use strict";
  const D = JSON.parse(document.getElementById("event-data").textContent);
  const table = document.getElementById("eb-table");
  const head = table.tHead, body = table.tBodies[0];
  const filter = document.getElementById("eb-filter");
  const caseSelect = document.getElementById("eb-case");
  const outcomeSelect = document.getElementById("eb-outcome");
  const count = document.getElementById("eb-count");
  const detail = document.getElementById("eb-detail");
  const SVG = "http://www.w3.org/2000/svg";
  let sortKey = "id", sortDir = 1, selected = null, timer = null;

  function cellText(row, c) {
    const v = row[c.key];
    return v === null || v === undefined ? "" : String(v);
  }
  function options(select, key) {
    [...new Set(D.events.map(r => r[key]).filter(v => v))].sort().forEach(v => {
      const o = document.createElement("option"); o.value = v; o.textContent = v;
      select.appendChild(o);
    });
  }
  const tr = document.createElement("tr");
  D.columns.forEach(c => {
    const th = document.createElement("th");
    th.textContent = c.label; th.dataset.key = c.key;
    th.addEventListener("click", () => {
      sortDir = sortKey === c.key ? -sortDir : 1; sortKey = c.key; render();
    });
    tr.appendChild(th);
  });
  head.appendChild(tr);
  options(caseSelect, "case"); options(outcomeSelect, "outcome");

  function visible() {
    const words = filter.value.toLowerCase().split(/\s+/).filter(w => w);
    return D.events.filter(r => {
      if (caseSelect.value && r.case !== caseSelect.value) return false;
      if (outcomeSelect.value && r.outcome !== outcomeSelect.value) return false;
      const text = D.columns.map(c => cellText(r, c)).join(" ").toLowerCase()
        + " " + r.contact_type;
      return words.every(w => text.includes(w));
    });
  }
  function render() {
    const column = D.columns.find(c => c.key === sortKey);
    const rows = visible().sort((a, b) => {
      const x = a[sortKey], y = b[sortKey];
      if (x === null || x === "") return 1;
      if (y === null || y === "") return -1;
      return sortDir * (column.number ? x - y : String(x).localeCompare(String(y)));
    });
    body.textContent = "";
    rows.forEach(r => {
      const row = document.createElement("tr");
      row.dataset.id = r.id;
      if (r.id === selected) row.className = "eb-selected";
      D.columns.forEach(c => {
        const td = document.createElement("td");
        td.textContent = cellText(r, c);
        if (c.key === "outcome" && r.outcome === "dangerous") td.className = "eb-dangerous";
        row.appendChild(td);
      });
      row.addEventListener("click", () => show(r.id));
      body.appendChild(row);
    });
    head.querySelectorAll("th").forEach(th => th.setAttribute("aria-sort",
      th.dataset.key === sortKey ? (sortDir > 0 ? "ascending" : "descending") : "none"));
    count.textContent = rows.length + " of " + D.events.length + " events";
  }
  [filter, caseSelect, outcomeSelect].forEach(el => el.addEventListener("input", render));

  function el(name, attrs, parent) {
    const e = document.createElementNS(SVG, name);
    Object.entries(attrs).forEach(([k, v]) => e.setAttribute(k, v));
    if (parent) parent.appendChild(e);
    return e;
  }
  // a line chart of series over t (ms), with vertical markers and a moving cursor
  function chart(t, series, markers, yLabel, yMax) {
    const W = 460, H = 190, L = 44, R = 8, T = 8, B = 28;
    const svg = el("svg", {width: W, height: H, viewBox: "0 0 " + W + " " + H});
    const t0 = t[0], t1 = Math.max(t[t.length - 1], t0 + 1);
    // the range follows the data; a reference line (clip) is drawn only where it falls inside
    let top = yMax || 0;
    series.filter(s => !s.clip).forEach(s => s.values.forEach(v => {
      if (v !== null && v > top) top = v;
    }));
    top = top > 0 ? top * 1.08 : 1;
    const X = v => L + (W - L - R) * (v - t0) / (t1 - t0);
    const Y = v => T + (H - T - B) * (1 - v / top);
    el("line", {x1: L, y1: Y(0), x2: W - R, y2: Y(0), stroke: "#888"}, svg);
    el("line", {x1: L, y1: T, x2: L, y2: H - B, stroke: "#888"}, svg);
    const label = (x, y, text, anchor) => {
      const e = el("text", {x: x, y: y, "font-size": 10, "text-anchor": anchor || "middle"}, svg);
      e.textContent = text;
    };
    label(L - 4, Y(top / 1.08) + 4, (top / 1.08).toPrecision(3), "end");
    label(L - 4, Y(0) + 4, "0", "end");
    label(X(t0), H - 12, t0 + " ms"); label(X(t1), H - 12, t1 + " ms", "end");
    label((L + W) / 2, H - 2, "time since first contact (ms); " + yLabel);
    markers.forEach(m => {
      if (m.at === null || m.at === undefined) return;
      el("line", {x1: X(m.at), y1: T, x2: X(m.at), y2: H - B, stroke: m.colour,
        "stroke-dasharray": "3,3"}, svg);
    });
    series.forEach(s => {
      let d = "", pen = false;
      s.values.forEach((v, i) => {
        if (v === null || v > top) { pen = false; return; }
        d += (pen ? "L" : "M") + X(t[i]).toFixed(1) + "," + Y(v).toFixed(1); pen = true;
      });
      if (d) el("path", {d: d, fill: "none", stroke: s.colour, "stroke-width": 1.4,
        "stroke-dasharray": s.dash || ""}, svg);
    });
    const cursor = el("line", {x1: L, y1: T, x2: L, y2: H - B, stroke: "#222"}, svg);
    svg.moveTo = i => { cursor.setAttribute("x1", X(t[i])); cursor.setAttribute("x2", X(t[i])); };
    return svg;
  }
  function legend(items) {
    const p = document.createElement("div"); p.className = "eb-legend";
    items.forEach(([c, text]) => {  // text, never markup: names come from the data
      const mark = document.createElement("span");
      mark.style.color = c; mark.textContent = "\u25AC ";
      p.appendChild(mark); p.appendChild(document.createTextNode(text + "   "));
    });
    return p;
  }
  function branchTable(b, decided) {
    const t = document.createElement("table");
    const cols = [["reaction", "reaction"], ["variant", "variant"], ["peak", "peak (N)"],
      ["final", "final (N)"], ["release_ms", "freed after (ms)"],
      ["over_limit", "over ISO limit"], ["hard_limit", "hard limit"], ["failure", "failure"]];
    t.innerHTML = "<tr>" + cols.map(c => "<th>" + c[1] + "</th>").join("") + "</tr>";
    b.rows.forEach(r => {
      const row = t.insertRow();
      const variant = D.policy ? D.policy.opening_variant : "";
      const same = r.reaction === decided && (!r.variant || !variant || r.variant === variant);
      if (same || (decided === "zero-g fallback" && r.reaction === "zero_g")) {
        row.style.fontWeight = "bold";
      }
      cols.forEach(c => {
        const v = r[c[0]];
        row.insertCell().textContent = v === null ? "-" : (v === true ? "yes" : v === false ? "no" : v);
      });
    });
    return t;
  }
  function robot(frames, t, colours) {
    const S = 300, canvas = document.createElement("canvas");
    canvas.width = S; canvas.height = S;
    const ctx = canvas.getContext("2d"), reach = D.robot.reach;
    const P = (x, y) => [S / 2 + S / 2 * x / reach, S / 2 - S / 2 * y / reach];
    canvas.draw = i => {
      const f = frames[i];
      ctx.clearRect(0, 0, S, S);
      const C = [0, 1, 2].map(k => P(f[6 + 2 * k], f[7 + 2 * k]));
      ctx.fillStyle = "#ccc"; ctx.beginPath(); ctx.moveTo(...C[0]); ctx.lineTo(...C[1]);
      ctx.lineTo(...C[2]); ctx.closePath(); ctx.fill();
      [0, 1, 2].forEach(k => {
        const B = P(...D.robot.bases[k]), E = P(f[2 * k], f[2 * k + 1]);
        ctx.strokeStyle = colours[k]; ctx.lineWidth = 5;
        ctx.beginPath(); ctx.moveTo(...B); ctx.lineTo(...E); ctx.stroke();
        ctx.lineWidth = 3; ctx.beginPath(); ctx.moveTo(...E); ctx.lineTo(...C[k]); ctx.stroke();
        ctx.fillStyle = "#333"; ctx.fillRect(B[0] - 5, B[1] - 5, 10, 10);
      });
      if (f.length > 12) {
        const c = P(f[12], f[13]);
        ctx.fillStyle = "rgba(200,0,0,0.8)"; ctx.beginPath();
        ctx.arc(c[0], c[1], 6, 0, 2 * Math.PI); ctx.fill();
      }
      ctx.fillStyle = "#222"; ctx.font = "12px sans-serif";
      ctx.fillText("t = " + t[i] + " ms", 8, 16);
    };
    return canvas;
  }
  function show(id) {
    selected = id; render();
    if (timer) { clearInterval(timer); timer = null; }
    const d = D.details[String(id)];
    detail.hidden = false; detail.textContent = "";
    const h = document.createElement("h3");
    const listed = D.events.find(r => r.id === id);
    const why = listed && listed.decision.startsWith("failed") ? listed.decision
      : "no contact happened";
    h.textContent = d ? d.title : "event " + id + ": no samples (" + why + ")";
    detail.appendChild(h);
    if (!d) return;
    const facts = document.createElement("p");
    const dec = d.decision;
    facts.textContent = (d.detected_ms === null ? "not detected" : "detected "
      + d.detected_ms + " ms after the first contact") + (dec ? "; the recommended policy: "
      + dec.reaction + " at " + dec.at_ms + " ms (" + Object.entries(dec).filter(([k]) =>
        !["reaction", "at_ms"].includes(k)).map(([k, v]) => k + ": " + v).join(", ") + ")" : "");
    detail.appendChild(facts);
    const panels = document.createElement("div"); panels.className = "eb-panels";
    const left = document.createElement("div"), right = document.createElement("div");
    const markers = [{at: 0, colour: "#9467bd"}, {at: d.detected_ms, colour: "#1f77b4"},
      {at: dec ? dec.at_ms : null, colour: "#000"}, {at: d.end_ms, colour: "#999"}];
    const limit = d.limit === null ? [] : [{values: d.t.map(() => d.limit), colour: "#d62728",
      dash: "4,3", clip: true}];
    const forces = chart(d.t, [...limit, {values: d.force, colour: "#9467bd"},
      {values: d.F_true, colour: "#555"}, {values: d.F_hat, colour: "#1f77b4"}], markers,
      "force (N)", 0);
    const charts = [forces];
    left.appendChild(forces);
    left.appendChild(legend([["#9467bd", "contact force"],
      ["#d62728", "ISO/TS 15066 limit" + (d.limit === null ? "" : " (" + d.limit + " N)")],
      ["#555", "|F_ext| true"], ["#1f77b4", "|F_ext_hat|"]]));
    const when = document.createElement("div"); when.className = "eb-legend";
    when.textContent = "dashed: first contact (purple), detection (blue), decision (black), "
      + "end of the contact (grey)";
    left.appendChild(when);
    if (d.p) {
      const th = D.policy ? [
        {values: d.t.map(() => D.policy.t_low), colour: "#17becf", dash: "2,3"},
        {values: d.t.map(() => D.policy.t_high), colour: "#d62728", dash: "2,3"}] : [];
      const probability = chart(d.t, [...th, {values: d.p, colour: "#ff7f0e"},
        {values: d.evidence, colour: "#2ca02c"}], markers, "p(clamping)", 1);
      charts.push(probability); left.appendChild(probability);
      const column = D.policy ? ", " + D.policy.probability : "";
      left.appendChild(legend([["#ff7f0e", "p(clamping)" + column],
        ["#2ca02c", "evidence since detection"], ["#17becf", "t_low"], ["#d62728", "t_high"]]));
    }
    const canvas = robot(d.frames, d.t, D.robot.colours);
    const slider = document.createElement("input");
    slider.type = "range"; slider.min = 0; slider.max = d.t.length - 1; slider.value = 0;
    const play = document.createElement("button"); play.textContent = "play";
    const go = i => { slider.value = i; canvas.draw(i); charts.forEach(c => c.moveTo(i)); };
    slider.addEventListener("input", () => go(+slider.value));
    play.addEventListener("click", () => {
      if (timer) { clearInterval(timer); timer = null; play.textContent = "play"; return; }
      play.textContent = "pause";
      timer = setInterval(() => {
        const i = (+slider.value + 1) % d.t.length; go(i);
      }, 40);
    });
    right.appendChild(canvas); right.appendChild(document.createElement("br"));
    right.appendChild(play); right.appendChild(slider);
    panels.appendChild(left); panels.appendChild(right); detail.appendChild(panels);
    const bh = document.createElement("h4");
    bh.textContent = d.branches.at_ms === null ? "No counterfactual branches" :
      "What each reaction would have done, started " + d.branches.at_ms + " ms after detection";
    detail.appendChild(bh);
    if (d.branches.rows.length) detail.appendChild(branchTable(d.branches, dec ? dec.reaction : null));
    go(0);
  }
  render();
})();
