// The report's rotatable 3-D view: test states' end-effector positions on a 2-D canvas, orthographic,
// painter-sorted, coloured by a chosen feature; objects, training traces, the table plane and labelled axes.
// No libraries and no network: the data is the JSON block #view3d-data of the page.
(function () {
  "use strict";
  var data = JSON.parse(document.getElementById("view3d-data").textContent);
  var canvas = document.getElementById("view3d");
  var ctx = canvas.getContext("2d");
  var select = document.getElementById("view3d-colour");
  var slider = document.getElementById("view3d-threshold");
  var sliderValue = document.getElementById("view3d-threshold-value");
  var RESET = { yaw: -0.7, pitch: 0.45, zoom: 1.2 };
  var VIEWS = {
    top: { yaw: 0, pitch: Math.PI / 2 - 0.001, zoom: 1.2 },
    front: { yaw: 0, pitch: 0, zoom: 1.2 },
    side: { yaw: -Math.PI / 2, pitch: 0, zoom: 1.2 },
    reset: RESET,
  };
  var view = { yaw: RESET.yaw, pitch: RESET.pitch, zoom: RESET.zoom };
  var colouring = data.colourings.length - 1;
  var threshold = 0;
  var pending = false;

  var everything = data.points.concat(Object.keys(data.objects).map(function (k) { return data.objects[k]; }));
  var lo = [0, 1, 2].map(function (a) { return Math.min.apply(null, everything.map(function (p) { return p[a]; })); });
  var hi = [0, 1, 2].map(function (a) { return Math.max.apply(null, everything.map(function (p) { return p[a]; })); });
  var centre = [0, 1, 2].map(function (a) { return (lo[a] + hi[a]) / 2; });
  var radius = Math.sqrt([0, 1, 2].reduce(function (s, a) { return s + Math.pow((hi[a] - lo[a]) / 2, 2); }, 0));

  function colour(v) {
    return data.palette[Math.max(0, Math.min(data.palette.length - 1, Math.round(v * (data.palette.length - 1))))];
  }

  // screen x, screen y (pixels) and depth (larger is farther) of a point
  function project(p) {
    var x = p[0] - centre[0], y = p[1] - centre[1], z = p[2] - centre[2];
    var cy = Math.cos(view.yaw), sy = Math.sin(view.yaw), cp = Math.cos(view.pitch), sp = Math.sin(view.pitch);
    var right = cy * x - sy * y, into = sy * x + cy * y;
    var up = cp * z + sp * into, depth = cp * into - sp * z;
    var scale = view.zoom * 0.5 * Math.min(canvas.width, canvas.height) / radius;
    return [canvas.width / 2 + scale * right, canvas.height / 2 - scale * up, depth];
  }

  function line(a, b, style, width, dash) {
    var p = project(a), q = project(b);
    ctx.strokeStyle = style;
    ctx.lineWidth = width;
    ctx.setLineDash(dash || []);
    ctx.beginPath();
    ctx.moveTo(p[0], p[1]);
    ctx.lineTo(q[0], q[1]);
    ctx.stroke();
    ctx.setLineDash([]);
  }

  function label(text, p, dx, dy, font, fill) {
    var s = project(p);
    ctx.font = font;
    ctx.fillStyle = fill;
    ctx.fillText(text, s[0] + dx, s[1] + dy);
  }

  function ticks(a) {
    var out = [];
    for (var t = Math.ceil(lo[a] / 0.5) * 0.5; t <= hi[a] + 1e-9; t += 0.5) out.push(Math.round(t * 10) / 10);
    return out;
  }

  // the nearer of two candidate values for one coordinate of an axis edge (so ticks sit in front)
  function nearer(edge, a, b) {
    return project(edge(a))[2] < project(edge(b))[2] ? a : b;
  }

  function axes(dpr) {
    var font = 13 * dpr + "px system-ui, sans-serif";
    var bold = "bold " + 15 * dpr + "px system-ui, sans-serif";
    ctx.textAlign = "center";
    ctx.textBaseline = "middle";
    var yx = nearer(function (v) { return [centre[0], v, lo[2]]; }, lo[1], hi[1]);
    var xy = nearer(function (v) { return [v, centre[1], lo[2]]; }, lo[0], hi[0]);
    var corner = [xy === lo[0] ? hi[0] : lo[0], yx, lo[2]];
    var edges = [
      { a: 0, at: function (t) { return [t, yx, lo[2]]; } },
      { a: 1, at: function (t) { return [xy, t, lo[2]]; } },
      { a: 2, at: function (t) { return [corner[0], corner[1], t]; } },
    ];
    var mid = project(centre);
    edges.forEach(function (e) {
      var from = project(e.at(lo[e.a])), to = project(e.at(hi[e.a]));
      if (Math.hypot(to[0] - from[0], to[1] - from[1]) < 40 * dpr) return;  // seen end-on: no room for ticks
      line(e.at(lo[e.a]), e.at(hi[e.a]), "#444", 1.5 * dpr);
      ticks(e.a).forEach(function (t) {
        var s = project(e.at(t));
        var dx = s[0] - mid[0], dy = s[1] - mid[1], n = Math.sqrt(dx * dx + dy * dy) || 1;
        ctx.font = font;
        ctx.fillStyle = "#222";
        ctx.fillText(t.toFixed(1), s[0] + 18 * dpr * dx / n, s[1] + 18 * dpr * dy / n);
      });
      var end = e.at(hi[e.a] + 0.12 * (hi[e.a] - lo[e.a]));
      label("xyz"[e.a] + " (m)", end, 0, 0, bold, "#000");
    });
  }

  function draw() {
    pending = false;
    var dpr = window.devicePixelRatio || 1;
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    ctx.fillStyle = "#fff";
    ctx.fillRect(0, 0, canvas.width, canvas.height);
    var corners = [[lo[0], lo[1], 0], [hi[0], lo[1], 0], [hi[0], hi[1], 0], [lo[0], hi[1], 0]].map(project);
    ctx.fillStyle = "rgba(120, 120, 120, 0.12)";
    ctx.beginPath();
    corners.forEach(function (c, i) { if (i) ctx.lineTo(c[0], c[1]); else ctx.moveTo(c[0], c[1]); });
    ctx.closePath();
    ctx.fill();
    axes(dpr);
    var values = data.colourings[colouring].values;
    var shown = [];
    data.points.forEach(function (p, i) {
      if (values[i] >= threshold) shown.push([project(p), values[i]]);
    });
    shown.sort(function (a, b) { return b[0][2] - a[0][2]; });
    shown.forEach(function (s) {
      var v = s[1];
      ctx.globalAlpha = 0.25 + 0.75 * v;
      ctx.fillStyle = colour(v);
      ctx.beginPath();
      ctx.arc(s[0][0], s[0][1], (1.3 + 2.7 * v) * dpr * Math.sqrt(view.zoom), 0, 2 * Math.PI);
      ctx.fill();
    });
    ctx.globalAlpha = 1;
    data.colourings[colouring].traces.forEach(function (trace) {
      for (var k = 1; k < trace.length; k++) line(trace[k - 1], trace[k], "crimson", 2 * dpr);
      var start = project(trace[0]);
      ctx.fillStyle = "crimson";
      ctx.beginPath();
      ctx.arc(start[0], start[1], 4 * dpr, 0, 2 * Math.PI);
      ctx.fill();
    });
    Object.keys(data.objects).forEach(function (name) {
      var p = data.objects[name];
      if (p[2] !== 0) line(p, [p[0], p[1], 0], "crimson", 1.5 * dpr, [4 * dpr, 4 * dpr]);
      var s = project(p);
      ctx.fillStyle = "#fff";
      ctx.strokeStyle = "crimson";
      ctx.lineWidth = 2.5 * dpr;
      ctx.beginPath();
      ctx.arc(s[0], s[1], 7 * dpr, 0, 2 * Math.PI);
      ctx.fill();
      ctx.stroke();
      ctx.textAlign = "left";
      label(name, p, 11 * dpr, -11 * dpr, "bold " + 15 * dpr + "px system-ui, sans-serif", "#000");
    });
    ctx.textAlign = "left";
    ctx.font = 13 * dpr + "px system-ui, sans-serif";
    ctx.fillStyle = "#333";
    ctx.fillText(data.colourings[colouring].name, 12 * dpr, 20 * dpr);
    ctx.fillText(shown.length + " of " + data.points.length + " sampled states shown", 12 * dpr, 40 * dpr);
    document.body.setAttribute("data-view3d-points", String(shown.length));
  }

  function redraw() {
    if (!pending) {
      pending = true;
      window.requestAnimationFrame(draw);
    }
  }

  function resize() {
    var dpr = window.devicePixelRatio || 1;
    canvas.width = Math.round(canvas.clientWidth * dpr);
    canvas.height = Math.round(canvas.clientHeight * dpr);
    draw();
  }

  data.colourings.forEach(function (c, i) {
    var option = document.createElement("option");
    option.value = String(i);
    option.textContent = c.name;
    select.appendChild(option);
  });
  select.value = String(colouring);
  select.addEventListener("change", function () { colouring = Number(select.value); redraw(); });
  slider.addEventListener("input", function () {
    threshold = Number(slider.value);
    sliderValue.textContent = threshold.toFixed(2);
    redraw();
  });
  document.querySelectorAll("button[data-view]").forEach(function (button) {
    button.addEventListener("click", function () {
      var v = VIEWS[button.getAttribute("data-view")];
      view.yaw = v.yaw;
      view.pitch = v.pitch;
      view.zoom = v.zoom;
      redraw();
    });
  });
  document.getElementById("view3d-bar").style.background = "linear-gradient(to right, " + data.palette.join(", ") + ")";
  var drag = null;
  canvas.addEventListener("pointerdown", function (e) {
    drag = [e.clientX, e.clientY];
    canvas.setPointerCapture(e.pointerId);
  });
  canvas.addEventListener("pointerup", function () { drag = null; });
  canvas.addEventListener("pointermove", function (e) {
    if (!drag) return;
    view.yaw -= (e.clientX - drag[0]) * 0.01;
    view.pitch = Math.max(-Math.PI / 2, Math.min(Math.PI / 2, view.pitch + (e.clientY - drag[1]) * 0.01));
    drag = [e.clientX, e.clientY];
    redraw();
  });
  canvas.addEventListener("wheel", function (e) {
    e.preventDefault();
    view.zoom = Math.max(0.3, Math.min(8, view.zoom * Math.exp(-e.deltaY * 0.001)));
    redraw();
  }, { passive: false });
  window.addEventListener("resize", resize);
  resize();
})();
