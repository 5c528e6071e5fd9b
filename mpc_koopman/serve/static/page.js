"use strict";
// The participant's page of `mpc-koopman serve`: draws what the server sends, sends the
// devices' state. The server owns the simulation; nothing here decides a trial.
//
// Input layer (window.mpcInput): the arrow keys (and W/A/S/D) held, and the gamepads of the
// Gamepad API read through mpcInput.gamepads() (a test may replace that function to inject a
// gamepad). The window program's bindings: input 0 (main engine) = right stick up, Up/W
// (+) and Down/S (-); input 1 (side engines) = left stick sideways, Right/D and Left/A. The
// stick's dead zone is the window program's: |v| <= dz reads 0, the rest rescaled to [0, 1].
// The keys are sent as held (+1/-1/0); the server ramps them as the window program does.

(() => {
  const canvas = document.getElementById("scene");
  const ctx = canvas.getContext("2d");
  const screen = document.getElementById("screen");
  const screenText = document.getElementById("screen-text");
  const go = document.getElementById("go");
  const hud = document.getElementById("hud");
  const status = document.getElementById("status");

  const W = 600, H = 400, PANEL = 80;                  // logical px: the scene and the panel
  const SKY = "rgb(12,14,40)", GROUND = "rgb(205,205,210)", PAD = "#fff", FLAG = "rgb(204,204,0)";
  const GOAL = "rgb(0,200,0)", HULL = "rgb(128,102,230)", EDGE = "rgb(77,77,128)", LEG = "rgb(150,130,235)";
  const DECISION = {passed: "rgb(40,200,60)", replaced: "rgb(240,170,30)", blended: "rgb(70,140,240)",
    limited: "rgb(170,100,230)", blocked: "rgb(220,45,45)", filtered: "rgb(40,200,210)",
    changed: "rgb(240,110,180)"};
  const KEYS = [[["ArrowUp", "w", "W"], ["ArrowDown", "s", "S"]],
                [["ArrowRight", "d", "D"], ["ArrowLeft", "a", "A"]],
                [["i", "I"], ["k", "K"]], [["l", "L"], ["j", "J"]]];
  // Gamepad API standard mapping: axes[0] left stick x, axes[3] right stick y (down = +1).
  const AXES = [[3, true], [0, false]];

  const token = location.pathname.split("/").filter(Boolean).pop() || "";
  let hello = null, stage = null, scene = null, frame = null, trial = null;
  let seq = 0, ws = null, finished = false, refused = false;

  const input = window.mpcInput = {
    held: new Set(),
    deadZone: 0.05,
    gamepads: () => (navigator.getGamepads ? Array.from(navigator.getGamepads()) : []),
    keys(nu) {
      const out = [];
      for (let i = 0; i < nu; i++) {
        const [pos, neg] = KEYS[i] || [[], []];
        out.push((pos.some(k => this.held.has(k)) ? 1 : 0) - (neg.some(k => this.held.has(k)) ? 1 : 0));
      }
      return out;
    },
    stick(nu) {
      const out = new Array(nu).fill(0), dz = this.deadZone;
      for (const pad of this.gamepads()) {
        if (!pad || pad.connected === false || !pad.axes) continue;
        for (let i = 0; i < nu && i < AXES.length; i++) {
          let v = Number(pad.axes[AXES[i][0]] ?? 0);
          if (!Number.isFinite(v)) v = 0;          // a faulty reading counts as rest
          if (AXES[i][1]) v = -v;
          if (Math.abs(v) <= dz) continue;
          out[i] += Math.sign(v) * (Math.abs(v) - dz) / (1 - dz);
        }
      }
      return out.map(v => Math.max(-1, Math.min(1, v)));
    },
    button() {                                     // any face button: continue
      return this.gamepads().some(p => p && p.buttons && p.buttons.slice(0, 4).some(b => b && b.pressed));
    },
  };

  function send(msg) {
    if (ws && ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify({...msg, seq: ++seq}));
  }

  function say(text, bad) {
    status.textContent = text;
    status.className = bad ? "bad" : "";
  }

  // -- screens -----------------------------------------------------------------------------
  function markdown(text) {                        // headings, bullets, paragraphs; text only
    const box = document.createDocumentFragment();
    let list = null;
    for (const line of text.split("\n")) {
      if (line.startsWith("# ")) {
        list = null;
        const h = document.createElement("h2"); h.textContent = line.slice(2); box.appendChild(h);
      } else if (line.startsWith("- ")) {
        if (!list) { list = document.createElement("ul"); box.appendChild(list); }
        const li = document.createElement("li"); li.textContent = line.slice(2); list.appendChild(li);
      } else if (line.trim()) {
        list = null;
        const p = document.createElement("p"); p.textContent = line; box.appendChild(p);
      } else {
        list = null;
      }
    }
    return box;
  }

  function showScreen(nodes, button) {
    screenText.textContent = "";
    screenText.appendChild(nodes);
    go.hidden = !button;
    if (button) go.textContent = button;
    screen.hidden = false;
  }

  function para(text, cls) {
    const p = document.createElement("p");
    p.textContent = text;
    if (cls) p.className = cls;
    return p;
  }

  function proceed() {
    if (!stage) return;
    if (stage.type === "consent") send({type: "consent", accept: true});
    else if (["instructions", "pause", "result"].includes(stage.type)) send({type: "continue", stage: stage.stage});
  }
  go.addEventListener("click", proceed);

  // -- the scene and the panel -------------------------------------------------------------
  function resize() {
    const dpr = window.devicePixelRatio || 1;
    const box = canvas.getBoundingClientRect();
    const w = Math.max(1, Math.round(box.width * dpr)), h = Math.max(1, Math.round(box.height * dpr));
    if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
    return [w / W, h / (H + PANEL)];
  }

  function px(x, y) { return [x * scene.px_per_m, H - y * scene.px_per_m]; }

  function polygon(points, fill, edge) {
    ctx.beginPath();
    points.forEach(([x, y], i) => { const [a, b] = px(x, y); i ? ctx.lineTo(a, b) : ctx.moveTo(a, b); });
    ctx.closePath();
    ctx.fillStyle = fill; ctx.fill();
    if (edge) { ctx.strokeStyle = edge; ctx.lineWidth = 1; ctx.stroke(); }
  }

  function placed(shape, x, y, th) {
    const c = Math.cos(th), s = Math.sin(th);
    return shape.map(([vx, vy]) => [x + c * vx - s * vy, y + s * vx + c * vy]);
  }

  function drawLander(x, pose) {
    ctx.fillStyle = SKY; ctx.fillRect(0, 0, W, H);
    ctx.beginPath();
    ctx.moveTo(0, H);
    for (const [tx, ty] of scene.terrain) ctx.lineTo(...px(tx, ty));
    ctx.lineTo(W, H); ctx.closePath(); ctx.fillStyle = GROUND; ctx.fill();
    const [x1, x2, py] = scene.pad;
    ctx.strokeStyle = PAD; ctx.lineWidth = 3;
    ctx.beginPath(); ctx.moveTo(...px(x1, py)); ctx.lineTo(...px(x2, py)); ctx.stroke();
    for (const fx of [x1, x2]) {
      const [bx, by] = px(fx, py), top = by - 50;
      ctx.lineWidth = 1; ctx.beginPath(); ctx.moveTo(bx, by); ctx.lineTo(bx, top); ctx.stroke();
      ctx.fillStyle = FLAG; ctx.beginPath();
      ctx.moveTo(bx, top); ctx.lineTo(bx, top + 10); ctx.lineTo(bx + 25, top + 5); ctx.closePath(); ctx.fill();
    }
    ctx.strokeStyle = GOAL; ctx.lineWidth = 2; ctx.beginPath();
    ctx.arc(...px(scene.goal[0], scene.goal[1]), scene.goal_radius * scene.px_per_m, 0, 2 * Math.PI);
    ctx.stroke();
    for (let i = 0; i + 2 < pose.length; i += 3) polygon(placed(scene.leg, pose[i], pose[i + 1], pose[i + 2]), LEG, EDGE);
    polygon(placed(scene.hull, x[0], x[1], x[2]), HULL, EDGE);
  }

  function drawState(x) {
    ctx.fillStyle = SKY; ctx.fillRect(0, 0, W, H);
    ctx.fillStyle = "#ebebeb"; ctx.font = "16px monospace";
    (x || []).forEach((v, i) => ctx.fillText(`x${i} = ${v.toFixed(3)}`, 20, 30 + 22 * i));
  }

  function bar(x0, y, width, value, colour) {
    const v = Math.max(-1, Math.min(1, value)), half = width / 2, len = Math.round(Math.abs(v) * half);
    ctx.fillStyle = colour;
    ctx.fillRect(v < 0 ? x0 + half - len : x0 + half, y, Math.max(len, 1), 6);
  }

  function drawPanel() {
    ctx.fillStyle = "rgb(24,24,28)"; ctx.fillRect(0, H, W, PANEL);
    ctx.font = "14px system-ui, sans-serif"; ctx.fillStyle = "#ebebeb"; ctx.textBaseline = "top";
    ctx.fillText(trial ? trial.header : "", 8, H + 6);
    const t = frame ? frame.t * hello.dt : 0, left = frame ? frame.left : (trial ? trial.max_steps * hello.dt : 0);
    const clock = `t = ${t.toFixed(1)} s   left ${left.toFixed(1)} s`;
    ctx.fillText(clock, W - 8 - ctx.measureText(clock).width, H + 6);
    const names = hello ? hello.names : [];
    ctx.font = "12px system-ui, sans-serif";
    names.forEach((name, i) => {
      const y = H + 26 + 26 * i;
      ctx.fillStyle = "rgb(150,150,160)"; ctx.fillText(name, 8, y + 2);
      ctx.fillStyle = "rgb(60,60,70)"; ctx.fillRect(90, y, 400, 24); ctx.fillRect(289, y, 2, 24);
      if (frame) {
        const d = frame.d ? frame.d[i] : "passed";
        bar(90, y + 1, 400, frame.u[i], "rgb(235,235,235)");
        if (frame.uo) bar(90, y + 9, 400, frame.uo[i], "rgb(140,140,140)");
        bar(90, y + 17, 400, frame.ua[i], DECISION[d] || DECISION.changed);
        if (frame.d) { ctx.fillStyle = DECISION[d] || DECISION.changed; ctx.fillText(d, 500, y + 6); }
      }
    });
    ctx.textBaseline = "alphabetic";
  }

  function draw() {
    const [sx, sy] = resize();
    ctx.setTransform(sx, 0, 0, sy, 0, 0);
    const x = frame ? frame.x : (trial ? trial.x : null);
    if (scene && scene.kind === "lander" && x) drawLander(x, frame ? frame.pose : trial.pose);
    else drawState(x);
    drawPanel();
  }

  function showHud() {
    if (!frame || !hello) { hud.textContent = ""; return; }
    const f = v => v.map(a => a.toFixed(2)).join(" ");
    hud.textContent = `${trial ? trial.header : ""} | t ${(frame.t * hello.dt).toFixed(2)} s | ` +
      `left ${frame.left.toFixed(1)} s | ` +
      `u ${f(frame.u)} | u* ${frame.uo ? f(frame.uo) : "-"} | applied ${f(frame.ua)}` +
      (frame.d ? ` | ${frame.d.join(" ")}` : "");
  }

  // -- the devices -------------------------------------------------------------------------
  let lastSent = "";
  function sendInput(force) {
    if (!stage || stage.type !== "trial" || !hello) return;
    const nu = hello.names.length;
    const u = input.stick(nu), keys = input.keys(nu);
    const now = JSON.stringify([u, keys]);
    if (!force && now === lastSent) return;
    lastSent = now;
    send({type: "input", t: performance.now(), stage: stage.stage, frame: frame ? frame.t : 0, u, keys});
  }

  const CONTROL = new Set(KEYS.flat(2));
  window.addEventListener("keydown", e => {
    if (CONTROL.has(e.key)) { input.held.add(e.key); e.preventDefault(); sendInput(true); }
    else if ((e.key === " " || e.key === "Enter") && !e.repeat) { e.preventDefault(); proceed(); }
  });
  window.addEventListener("keyup", e => {
    if (CONTROL.has(e.key)) { input.held.delete(e.key); e.preventDefault(); sendInput(true); }
  });
  window.addEventListener("blur", () => { input.held.clear(); sendInput(true); });
  window.addEventListener("resize", draw);

  let buttonWas = false, timer = null;
  function poll() {                                // the gamepad at the pace; its buttons continue
    sendInput(true);
    const pressed = input.button();
    if (pressed && !buttonWas) proceed();
    buttonWas = pressed;
  }

  // -- the server --------------------------------------------------------------------------
  const handlers = {
    hello(m) {
      hello = m; input.deadZone = m.dead_zone;
      clearInterval(timer); timer = setInterval(poll, 1000 / m.pace);
      say(`Connected as ${m.participant}.`);
    },
    consent(m) {
      const box = markdown(m.text);
      showScreen(box, "I agree");
    },
    instructions(m) { showScreen(markdown(m.text), "Start"); },
    pause(m) {
      const box = document.createDocumentFragment();
      const h = document.createElement("h2"); h.textContent = m.title; box.appendChild(h);
      m.lines.forEach(l => box.appendChild(para(l)));
      if (m.starts) box.appendChild(para("Press Space (or a gamepad button) to start."));
      showScreen(box, m.starts ? "Start" : null);
    },
    trial(m) {
      trial = m; scene = m.scene; frame = null; screen.hidden = true; lastSent = "";
      draw(); showHud(); sendInput(true);
    },
    frame(m) {
      if (!stage || m.stage !== stage.stage) return;
      frame = m; draw(); showHud(); sendInput(false);
    },
    result(m) {
      const box = document.createDocumentFragment();
      box.appendChild(para({success: "Landed!", crash: "Crashed", out_of_bounds: "Out of bounds",
        timeout: "Time is up"}[m.outcome] || m.outcome, "outcome"));
      box.appendChild(para("Space: continue"));
      showScreen(box, "Continue");
    },
    done(m) {
      finished = true;
      const box = document.createDocumentFragment();
      const h = document.createElement("h2"); h.textContent = "Session complete — thank you!"; box.appendChild(h);
      box.appendChild(para("Your completion code:"));
      box.appendChild(para(m.code, "code"));
      showScreen(box, null);
      say("Session complete. You may close this page.");
    },
    ping(m) { send({type: "pong", s: m.s, t: performance.now()}); },
    refused(m) { refused = true; say(m.reason, true); },
  };

  function connect() {
    const scheme = location.protocol === "https:" ? "wss" : "ws";
    ws = new WebSocket(`${scheme}://${location.host}/ws/${encodeURIComponent(token)}`);
    ws.onmessage = e => {
      const m = JSON.parse(e.data);
      if (["consent", "instructions", "pause", "trial", "result", "done"].includes(m.type)) stage = m;
      const h = handlers[m.type];
      if (h) h(m);
    };
    ws.onclose = e => {
      clearInterval(timer);
      if (finished) return;
      if (!refused) {
        say(e.code === 1008 || e.code === 1006 && !hello
          ? "The server refused this link. Check that you opened the whole link of your invitation."
          : "The connection was lost. Reload the page to continue where you stopped " +
            "(a trial cut off is flown again).", true);
      }
      screen.hidden = false;
      screenText.textContent = "";
      screenText.appendChild(para(status.textContent));
      go.hidden = true;
    };
  }

  draw();
  connect();
})();
