/* ecmp-viz page script, served by server/bridge.py from our own origin.
 *
 * - keys: Space play/pause, ←/→ one frame, Shift+←/→ ten, Home/End (←/→ no
 *   longer also orbit viser's camera, nor do they on a focused slider);
 * - a click or drag on a plot (uPlot's .u-over), on the phase bar or on a
 *   row of the events panel ([data-ecmp-bar]) seeks; a click on an event
 *   ([data-ecmp-seek-t]) goes to its start; the wheel zooms there; a double
 *   click resets;
 * - the plots' "now" line: a 2-px element over each plot, placed from the
 *   hidden [data-ecmp-now] element the server updates (never a data series);
 * - legend swatches: [data-ecmp-swatches] (JSON, label -> colour) puts a
 *   colour swatch in front of the label of the layer checkbox of that name.
 *
 * - software WebGL (SwiftShader, llvmpipe: e.g. headless Chromium without a
 *   GPU): the page's WebGL contexts are created without multisampling, which
 *   there costs ~40 % of a frame (benchmarks/viewer.py --browser-latency);
 *   window.__ecmpSoftwareGL holds the renderer's name (null: a GPU, nothing changed).
 *
 * Commands go to GET /ecmp/cmd with this tab's id and secret (sent by the
 * server when the tab connected). Nothing read from the page is evaluated;
 * labels are compared as text and colours must be #rrggbb.
 */
(function () {
  "use strict";
  /* ------------------------------------------------ software WebGL */
  window.__ecmpSoftwareGL = null;
  try {
    var probe = document.createElement("canvas").getContext("webgl2");
    var info = probe && probe.getExtension("WEBGL_debug_renderer_info");
    var renderer = info ? String(probe.getParameter(info.UNMASKED_RENDERER_WEBGL)) : "";
    var lose = probe && probe.getExtension("WEBGL_lose_context");
    if (lose) lose.loseContext();
    if (/swiftshader|llvmpipe|softpipe|software/i.test(renderer)) {
      window.__ecmpSoftwareGL = renderer;
      var getContext = HTMLCanvasElement.prototype.getContext;
      HTMLCanvasElement.prototype.getContext = function (kind, opts) {
        if (kind === "webgl2" || kind === "webgl") {
          opts = Object.assign({}, opts || {}, { antialias: false });
        }
        return getContext.call(this, kind, opts);
      };
    }
  } catch (e) { /* no WebGL: nothing to change */ }

  var inflight = false;
  var pending = null;
  window.__ecmpLog = [];

  function url(kind, arg) {
    var s = window.__ecmpSession;
    return "/ecmp/cmd?c=" + encodeURIComponent(s.c) + "&s=" + encodeURIComponent(s.s) +
      "&k=" + encodeURIComponent(kind) + "&a=" + encodeURIComponent(arg == null ? "" : String(arg));
  }

  function fire(kind, arg) {
    inflight = true;
    window.__ecmpLog.push([performance.now(), kind, String(arg)]);
    fetch(url(kind, arg), { cache: "no-store", credentials: "same-origin" })
      .catch(function () {})
      .then(function () {
        inflight = false;
        if (pending) { var p = pending; pending = null; fire(p[0], p[1]); }
      });
  }

  /* Discrete commands (keys, clicks) are sent at once; a drag's seeks are
     coalesced: at most one request in flight, the latest position wins. */
  function send(kind, arg, coalesce) {
    if (!window.__ecmpSession) return;
    if (coalesce && inflight) { pending = [kind, arg]; return; }
    fire(kind, arg);
  }
  window.__ecmpSend = send;

  /* ----------------------------------------------------------- keys */
  var KEYS = { " ": "space", "ArrowLeft": "left", "ArrowRight": "right", "Home": "home", "End": "end" };
  function typing(el) {
    if (!el) return false;
    var tag = el.tagName;
    if (tag === "INPUT" || tag === "TEXTAREA" || tag === "SELECT" || el.isContentEditable) {
      return !(tag === "INPUT" && (el.type === "checkbox" || el.type === "radio"));
    }
    var role = el.getAttribute && el.getAttribute("role");
    return role === "slider" || role === "combobox" || role === "listbox" || role === "option";
  }
  document.addEventListener("keydown", function (ev) {
    var k = KEYS[ev.key];
    if (!k || ev.ctrlKey || ev.metaKey || ev.altKey || typing(ev.target)) return;
    if ((k === "left" || k === "right") && ev.shiftKey) k = "shift+" + k;
    ev.preventDefault();
    /* A focused button would also "click" on Space's keyup: take the focus away. */
    if (ev.target && ev.target.tagName === "BUTTON") ev.target.blur();
    send("key", k, false);
  }, true);
  /* viser orbits the camera while an arrow key is held unless an input has the
     focus: ←/→ on a slider thumb (role=slider) or used by the timeline must not
     also turn the view (and re-render the scene while the redraw is on its
     way). Stopped on <html>, after the page's own handlers (React's root, ours
     above), before viser's listener on the document. */
  function stopCameraKey(ev) {
    if (ev.key !== "ArrowLeft" && ev.key !== "ArrowRight") return;
    if (ev.ctrlKey || ev.metaKey || ev.altKey) return;
    var t = ev.target;
    var onSlider = !!(t && t.getAttribute && t.getAttribute("role") === "slider");
    if (onSlider || !typing(t)) ev.stopPropagation();
  }
  document.documentElement.addEventListener("keydown", stopCameraKey, false);
  document.documentElement.addEventListener("keyup", stopCameraKey, false);

  /* ------------------------------------------------- seek and zoom */
  function target(el) {
    if (!el || !el.closest) return null;
    return el.closest("[data-ecmp-bar]") || el.closest(".uplot .u-over");
  }
  function fraction(el, ev) {
    var r = el.getBoundingClientRect();
    var f = r.width > 0 ? (ev.clientX - r.left) / r.width : 0.5;
    return Math.min(Math.max(f, 0), 1).toFixed(5);
  }
  /* The server replaces the bar's HTML while it moves: a drag remembers which
     element it is on (the bar, or the n-th plot) and finds it again. */
  var dragging = null;
  function dragTarget() {
    if (!dragging) return null;
    if (dragging.el.isConnected) return dragging.el;
    var all = document.querySelectorAll(dragging.bar ? "[data-ecmp-bar]" : ".uplot .u-over");
    return all[dragging.n] || null;
  }
  document.addEventListener("mousedown", function (ev) {
    var el = target(ev.target);
    if (!el || ev.button !== 0) return;
    var bar = el.hasAttribute("data-ecmp-bar");
    var all = document.querySelectorAll(bar ? "[data-ecmp-bar]" : ".uplot .u-over");
    dragging = { el: el, bar: bar, n: Array.prototype.indexOf.call(all, el) };
    ev.preventDefault();
    /* An event of the events rows: its start time (a number, sent as text). */
    var at = ev.target.closest && ev.target.closest("[data-ecmp-seek-t]");
    var t = at ? parseFloat(at.getAttribute("data-ecmp-seek-t")) : NaN;
    if (isFinite(t)) send("seekt", t.toFixed(6), false);
    else send("seek", fraction(el, ev), false);
  }, true);
  document.addEventListener("mousemove", function (ev) {
    if (!dragging) return;
    if (!(ev.buttons & 1)) { dragging = null; return; }
    var el = dragTarget();
    if (el) send("seek", fraction(el, ev), true);
  }, true);
  document.addEventListener("mouseup", function () { dragging = null; }, true);
  window.addEventListener("wheel", function (ev) {
    var el = target(ev.target);
    if (!el || ev.deltaY === 0) return;
    ev.preventDefault();
    send("zoom", fraction(el, ev) + (ev.deltaY < 0 ? ":in" : ":out"), true);
  }, { capture: true, passive: false });
  document.addEventListener("dblclick", function (ev) {
    if (!target(ev.target)) return;
    ev.preventDefault();
    send("zoom", "reset", false);
  }, true);

  /* --------------------------------------------- hover read-out */
  var hovering = false;
  window.addEventListener("mousemove", function (ev) {
    var t = ev.target;
    var onCanvas = t && t.tagName === "CANVAS" && t.hasAttribute("data-engine");
    if (onCanvas && ev.buttons === 0) {
      var r = t.getBoundingClientRect();
      if (r.width > 0 && r.height > 0) {
        hovering = true;
        send("hover", ((ev.clientX - r.left) / r.width).toFixed(4) + "," +
          ((ev.clientY - r.top) / r.height).toFixed(4) + "," + (r.width / r.height).toFixed(4), true);
      }
    } else if (hovering) {
      hovering = false;
      send("hover", "off", true);
    }
  }, true);

  /* ------------------------------------------------ the "now" line */
  function drawNow() {
    var st = document.querySelector("[data-ecmp-now]");
    var overs = document.querySelectorAll(".uplot .u-over");
    var t = st ? parseFloat(st.getAttribute("data-ecmp-now")) : NaN;
    var win = st ? (st.getAttribute("data-ecmp-win") || "").split(" ").map(parseFloat) : [];
    for (var i = 0; i < overs.length; i++) {
      var o = overs[i];
      var line = o.querySelector(".ecmp-now");
      if (!line) {
        line = document.createElement("div");
        line.className = "ecmp-now";
        line.style.cssText = "position:absolute;top:0;bottom:0;width:0;border-left:2px solid #000;" +
          "pointer-events:none;z-index:5";
        o.appendChild(line);
      }
      var f = (t - win[0]) / (win[1] - win[0]);
      var ok = isFinite(f) && f >= 0 && f <= 1;
      line.style.display = ok ? "block" : "none";
      if (ok) line.style.left = "calc(" + (100 * f).toFixed(3) + "% - 1px)";
    }
  }

  /* ----------------------------------------------- legend swatches */
  function drawSwatches() {
    var src = document.querySelectorAll("[data-ecmp-swatches]");
    if (!src.length) return;
    var map = {};
    for (var j = 0; j < src.length; j++) {
      try { Object.assign(map, JSON.parse(src[j].getAttribute("data-ecmp-swatches"))); } catch (e) {}
    }
    var labels = document.querySelectorAll("label");
    for (var i = 0; i < labels.length; i++) {
      var lab = labels[i];
      if (lab.querySelector(".ecmp-swatch")) continue;
      var text = lab.textContent;
      var spec = Object.prototype.hasOwnProperty.call(map, text) ? map[text] : null;
      if (!spec || !Array.isArray(spec.c)) continue;
      var box = document.createElement("span");
      box.className = "ecmp-swatch";
      box.setAttribute("data-layer", text);
      box.style.cssText = "display:inline-flex;align-items:center;gap:2px;margin-right:5px;vertical-align:middle";
      for (var k = 0; k < spec.c.length; k++) {
        var c = spec.c[k];
        if (!/^#[0-9a-f]{6}$/i.test(c)) continue;
        var sw = document.createElement("span");
        var css = "display:inline-block;";
        if (spec.s === "dot") css += "width:9px;height:9px;border-radius:50%;background:" + c;
        else if (spec.s === "fill") css += "width:14px;height:10px;opacity:0.75;background:" + c;
        else if (spec.s === "dash") css += "width:14px;height:4px;background:repeating-linear-gradient(90deg," + c + " 0 4px,transparent 4px 6px)";
        else css += "width:14px;height:4px;background:" + c;
        sw.style.cssText = css;
        box.appendChild(sw);
      }
      lab.insertBefore(box, lab.firstChild);
    }
  }

  var queued = false;
  function refresh() {
    if (queued) return;
    queued = true;
    requestAnimationFrame(function () { queued = false; drawNow(); drawSwatches(); });
  }
  function start() {
    new MutationObserver(refresh).observe(document.body, {
      subtree: true, childList: true, attributes: true, attributeFilter: ["data-ecmp-now", "data-ecmp-win"]
    });
    window.addEventListener("resize", refresh);
    refresh();
  }
  if (document.body) start(); else document.addEventListener("DOMContentLoaded", start);
})();
