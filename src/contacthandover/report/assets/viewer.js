/* ContactHandover report: a small WebGL viewer for the GLB scenes the report embeds.
 *
 * Classic script (no ES modules, so it runs from file:// without a server). Scenes arrive
 * as base64 GLB strings in window.CH_SCENES[id], set by scenes/<id>.js. Every element
 * <div class="ch-viewer" data-scene="id"> gets a canvas, layer toggles and view presets.
 * Reads what contacthandover.evaluation.scene_export writes: triangle meshes (mode 4) with
 * a PBR baseColorFactor, point clouds (mode 0) with COLOR_0, node matrices or TRS.
 * Controls: drag to orbit, shift/right-drag to pan, wheel to zoom, double-click to reset.
 */
(function () {
  "use strict";

  var SIDE_TURN = 1.1;  // radians from the receiver's line of sight
  var COMPONENTS = { SCALAR: 1, VEC2: 2, VEC3: 3, VEC4: 4, MAT4: 16 };
  var ARRAYS = { 5120: Int8Array, 5121: Uint8Array, 5122: Int16Array, 5123: Uint16Array,
    5125: Uint32Array, 5126: Float32Array };
  var NORMALISE = { 5120: 127, 5121: 255, 5122: 32767, 5123: 65535, 5125: 1, 5126: 1 };

  function base64Bytes(text) {
    var bin = atob(text), out = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
    return out;
  }

  // ---- 4x4 column-major matrices -------------------------------------------------------
  function identity() { return [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]; }
  function multiply(a, b) {
    var o = new Array(16);
    for (var c = 0; c < 4; c++)
      for (var r = 0; r < 4; r++) {
        var s = 0;
        for (var k = 0; k < 4; k++) s += a[k * 4 + r] * b[c * 4 + k];
        o[c * 4 + r] = s;
      }
    return o;
  }
  function trs(t, q, s) {
    t = t || [0, 0, 0]; q = q || [0, 0, 0, 1]; s = s || [1, 1, 1];
    var x = q[0], y = q[1], z = q[2], w = q[3];
    return [
      (1 - 2 * (y * y + z * z)) * s[0], 2 * (x * y + z * w) * s[0], 2 * (x * z - y * w) * s[0], 0,
      2 * (x * y - z * w) * s[1], (1 - 2 * (x * x + z * z)) * s[1], 2 * (y * z + x * w) * s[1], 0,
      2 * (x * z + y * w) * s[2], 2 * (y * z - x * w) * s[2], (1 - 2 * (x * x + y * y)) * s[2], 0,
      t[0], t[1], t[2], 1];
  }
  function transformPoint(m, x, y, z) {
    return [m[0] * x + m[4] * y + m[8] * z + m[12], m[1] * x + m[5] * y + m[9] * z + m[13],
      m[2] * x + m[6] * y + m[10] * z + m[14]];
  }
  function perspective(fovy, aspect, near, far) {
    var f = 1 / Math.tan(fovy / 2), nf = 1 / (near - far);
    return [f / aspect, 0, 0, 0, 0, f, 0, 0, 0, 0, (far + near) * nf, -1, 0, 0, 2 * far * near * nf, 0];
  }
  function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
  function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
  function norm(a) { var l = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / l, a[1] / l, a[2] / l]; }
  function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
  function lookAt(eye, target, up) {
    var z = norm(sub(eye, target)), x = norm(cross(up, z)), y = cross(z, x);
    return [x[0], y[0], z[0], 0, x[1], y[1], z[1], 0, x[2], y[2], z[2], 0,
      -dot(x, eye), -dot(y, eye), -dot(z, eye), 1];
  }

  // ---- GLB ----------------------------------------------------------------------------
  function parseGLB(bytes) {
    var view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
    if (view.getUint32(0, true) !== 0x46546c67) throw new Error("not a GLB file");
    var offset = 12, json = null, bin = null;
    while (offset < bytes.byteLength) {
      var len = view.getUint32(offset, true), type = view.getUint32(offset + 4, true);
      var chunk = bytes.subarray(offset + 8, offset + 8 + len);
      if (type === 0x4e4f534a) json = JSON.parse(new TextDecoder().decode(chunk));
      else if (type === 0x004e4942) bin = chunk;
      offset += 8 + len;
    }
    if (!json) throw new Error("GLB without a JSON chunk");

    function accessor(index) {
      var acc = json.accessors[index], bv = json.bufferViews[acc.bufferView];
      var Type = ARRAYS[acc.componentType], n = COMPONENTS[acc.type];
      var start = (bv.byteOffset || 0) + (acc.byteOffset || 0);
      var stride = bv.byteStride || n * Type.BYTES_PER_ELEMENT;
      var out = new Float32Array(acc.count * n);
      var dv = new DataView(bin.buffer, bin.byteOffset, bin.byteLength);
      var scale = acc.normalized ? NORMALISE[acc.componentType] : 1;
      var getters = { 5120: "getInt8", 5121: "getUint8", 5122: "getInt16", 5123: "getUint16",
        5125: "getUint32", 5126: "getFloat32" };
      var get = getters[acc.componentType];
      for (var i = 0; i < acc.count; i++)
        for (var k = 0; k < n; k++)
          out[i * n + k] = dv[get](start + i * stride + k * Type.BYTES_PER_ELEMENT, true) / scale;
      return { data: out, size: n, count: acc.count };
    }

    var layers = [];
    function visit(nodeIndex, parent) {
      var node = json.nodes[nodeIndex];
      var local = node.matrix ? node.matrix.slice() : trs(node.translation, node.rotation, node.scale);
      var world = multiply(parent, local);
      if (node.mesh !== undefined) {
        var mesh = json.meshes[node.mesh];
        mesh.primitives.forEach(function (prim) {
          var mode = prim.mode === undefined ? 4 : prim.mode;
          var pos = accessor(prim.attributes.POSITION);
          var idx = prim.indices !== undefined ? accessor(prim.indices).data : null;
          var base = [0.7, 0.7, 0.7, 1];
          if (prim.material !== undefined) {
            var pbr = json.materials[prim.material].pbrMetallicRoughness || {};
            if (pbr.baseColorFactor) base = pbr.baseColorFactor;
          }
          var col = prim.attributes.COLOR_0 !== undefined ? accessor(prim.attributes.COLOR_0) : null;
          var count = idx ? idx.length : pos.count;
          var P = new Float32Array(count * 3), C = new Float32Array(count * 3);
          for (var i = 0; i < count; i++) {
            var v = idx ? idx[i] : i;
            var p = transformPoint(world, pos.data[3 * v], pos.data[3 * v + 1], pos.data[3 * v + 2]);
            P[3 * i] = p[0]; P[3 * i + 1] = p[1]; P[3 * i + 2] = p[2];
            for (var k = 0; k < 3; k++) C[3 * i + k] = col ? col.data[v * col.size + k] : base[k];
          }
          var N = null;
          if (mode === 4) {  // flat normals, one per triangle
            N = new Float32Array(count * 3);
            for (var t = 0; t + 2 < count; t += 3) {
              var a = [P[3 * t], P[3 * t + 1], P[3 * t + 2]];
              var e1 = sub([P[3 * t + 3], P[3 * t + 4], P[3 * t + 5]], a);
              var e2 = sub([P[3 * t + 6], P[3 * t + 7], P[3 * t + 8]], a);
              var nn = norm(cross(e1, e2));
              for (var j = 0; j < 3; j++) N.set(nn, 3 * (t + j));
            }
          }
          layers.push({ name: node.name || mesh.name || "layer " + layers.length, mode: mode,
            positions: P, colors: C, normals: N, count: count, visible: true });
        });
      }
      (node.children || []).forEach(function (c) { visit(c, world); });
    }
    var scene = json.scenes[json.scene || 0];
    scene.nodes.forEach(function (n) { visit(n, identity()); });
    return layers;
  }

  function bounds(layers, names) {
    var lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
    layers.forEach(function (L) {
      if (names && names.indexOf(L.name) < 0) return;
      for (var i = 0; i < L.count; i++)
        for (var k = 0; k < 3; k++) {
          var v = L.positions[3 * i + k];
          if (v < lo[k]) lo[k] = v;
          if (v > hi[k]) hi[k] = v;
        }
    });
    if (!isFinite(lo[0])) return null;
    return { lo: lo, hi: hi, centre: [0, 1, 2].map(function (k) { return 0.5 * (lo[k] + hi[k]); }),
      radius: 0.5 * Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]) };
  }

  // ---- WebGL --------------------------------------------------------------------------
  var MESH_VS = "attribute vec3 aPos; attribute vec3 aNormal; attribute vec3 aColor;" +
    "uniform mat4 uView; uniform mat4 uProj; varying vec3 vColor; varying vec3 vNormal;" +
    "void main(){ vColor=aColor; vNormal=mat3(uView)*aNormal; gl_Position=uProj*uView*vec4(aPos,1.0); }";
  var MESH_FS = "precision mediump float; varying vec3 vColor; varying vec3 vNormal;" +
    "void main(){ vec3 n=normalize(vNormal); if(!gl_FrontFacing) n=-n;" +
    " float key=max(dot(n,normalize(vec3(0.4,0.7,0.6))),0.0); float fill=max(dot(n,vec3(0.0,0.0,1.0)),0.0);" +
    " gl_FragColor=vec4(vColor*(0.28+0.5*key+0.35*fill),1.0); }";
  var POINT_VS = "attribute vec3 aPos; attribute vec3 aColor; uniform mat4 uView; uniform mat4 uProj;" +
    "uniform float uSize; varying vec3 vColor;" +
    "void main(){ vColor=aColor; gl_Position=uProj*uView*vec4(aPos,1.0); gl_PointSize=uSize; }";
  var POINT_FS = "precision mediump float; varying vec3 vColor; uniform float uRound;" +
    "void main(){ if(uRound>0.5){ vec2 d=gl_PointCoord-vec2(0.5); if(dot(d,d)>0.25) discard; }" +
    " gl_FragColor=vec4(vColor,1.0); }";

  function compile(gl, vs, fs) {
    function shader(type, src) {
      var s = gl.createShader(type);
      gl.shaderSource(s, src); gl.compileShader(s);
      if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
      return s;
    }
    var p = gl.createProgram();
    gl.attachShader(p, shader(gl.VERTEX_SHADER, vs));
    gl.attachShader(p, shader(gl.FRAGMENT_SHADER, fs));
    gl.linkProgram(p);
    if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(p));
    return p;
  }
  function buffer(gl, data) {
    var b = gl.createBuffer();
    gl.bindBuffer(gl.ARRAY_BUFFER, b); gl.bufferData(gl.ARRAY_BUFFER, data, gl.STATIC_DRAW);
    return b;
  }

  function floorGrid(b) {
    var half = Math.max(2.5, Math.ceil(b.radius + 1)), step = 0.5, P = [], C = [];
    var cx = Math.round(b.centre[0] / step) * step, cz = Math.round(b.centre[2] / step) * step;
    for (var s = -half; s <= half + 1e-9; s += step) {
      P.push(cx + s, 0, cz - half, cx + s, 0, cz + half, cx - half, 0, cz + s, cx + half, 0, cz + s);
    }
    for (var i = 0; i < P.length / 3; i++) C.push(0.78, 0.79, 0.81);
    return { name: "floor", mode: 1, positions: new Float32Array(P), colors: new Float32Array(C),
      normals: null, count: P.length / 3, visible: true };
  }

  function Viewer(container, layers, legend) {
    this.container = container;
    this.layers = layers;
    this.legend = legend || {};
    var canvas = document.createElement("canvas");
    canvas.className = "ch-canvas";
    container.appendChild(canvas);
    this.canvas = canvas;
    var gl = canvas.getContext("webgl", { antialias: true, preserveDrawingBuffer: true });
    if (!gl) throw new Error("WebGL is not available in this browser");
    this.gl = gl;
    this.meshProgram = compile(gl, MESH_VS, MESH_FS);
    this.pointProgram = compile(gl, POINT_VS, POINT_FS);
    this.all = bounds(layers) || { centre: [0, 0, 0], radius: 1 };
    this.focus = bounds(layers, ["object", "gripper", "contacts_ground_truth",
      "contacts_predicted", "contacts_in_gripper"]) || this.all;
    this.floor = floorGrid(this.all);
    var self = this;
    layers.concat([this.floor]).forEach(function (L) {
      L.posBuf = buffer(gl, L.positions);
      L.colBuf = buffer(gl, L.colors);
      if (L.normals) L.nrmBuf = buffer(gl, L.normals);
    });
    this.buildControls();
    this.preset("close");
    this.bindInput();
    var resize = function () { self.resize(); };
    window.addEventListener("resize", resize);
    this.resize();
  }

  Viewer.prototype.buildControls = function () {
    var self = this, bar = document.createElement("div");
    bar.className = "ch-viewer-controls";
    [["close", "object close-up"], ["scene", "whole scene"], ["eye", "receiver's eyes"]].forEach(
      function (p) {
        var b = document.createElement("button");
        b.type = "button"; b.textContent = p[1];
        b.addEventListener("click", function () { self.preset(p[0]); });
        bar.appendChild(b);
      });
    var list = document.createElement("div");
    list.className = "ch-viewer-layers";
    this.layers.forEach(function (L) {
      var label = document.createElement("label"), box = document.createElement("input");
      box.type = "checkbox"; box.checked = true;
      box.addEventListener("change", function () { L.visible = box.checked; self.draw(); });
      var sw = document.createElement("span");
      sw.className = "swatch";
      sw.style.background = "rgb(" + [0, 1, 2].map(function (k) {
        return Math.round(255 * L.colors[k]); }).join(",") + ")";
      label.appendChild(box); label.appendChild(sw);
      label.appendChild(document.createTextNode(" " + (self.legend[L.name] || L.name)));
      list.appendChild(label);
    });
    this.container.appendChild(bar);
    this.container.appendChild(list);
  };

  Viewer.prototype.preset = function (name) {
    var f = this.focus;
    this.target = f.centre.slice();
    if (name === "eye" && this.layerCentre("eye")) {
      var d = sub(this.layerCentre("eye"), this.target);
      var length = Math.hypot(d[0], d[1], d[2]);
      this.distance = 0.8 * length;  // just in front of the eyes
      this.azimuth = Math.atan2(d[0], d[2]);
      this.elevation = Math.asin(d[1] / length);
    } else if (name === "scene") {
      this.target = this.all.centre.slice();
      this.distance = 2.4 * this.all.radius;
      this.azimuth = this.sideAzimuth(); this.elevation = 0.45;
    } else {
      this.distance = Math.max(3.0 * f.radius, 0.25);
      this.azimuth = this.sideAzimuth(); this.elevation = 0.3;
    }
    this.draw();
  };

  /** Azimuth looking at the handover from the side, the receiver to the left, turned a
   *  little toward the receiver (so the gripper does not hide the object). */
  Viewer.prototype.sideAzimuth = function () {
    var eye = this.layerCentre("eye");
    if (!eye) return 0.9;
    var d = sub(eye, this.focus.centre);
    return Math.atan2(d[0], d[2]) + SIDE_TURN;
  };

  Viewer.prototype.layerCentre = function (name) {
    var b = bounds(this.layers, [name]);
    return b ? b.centre : null;
  };

  Viewer.prototype.bindInput = function () {
    var self = this, c = this.canvas, last = null, mode = null;
    c.addEventListener("contextmenu", function (e) { e.preventDefault(); });
    c.addEventListener("pointerdown", function (e) {
      last = [e.clientX, e.clientY];
      mode = (e.button === 2 || e.shiftKey) ? "pan" : "orbit";
      c.setPointerCapture(e.pointerId);
    });
    c.addEventListener("pointermove", function (e) {
      if (!last) return;
      var dx = e.clientX - last[0], dy = e.clientY - last[1];
      last = [e.clientX, e.clientY];
      if (mode === "orbit") {
        self.azimuth -= dx * 0.01;
        self.elevation = Math.max(-1.5, Math.min(1.5, self.elevation + dy * 0.01));
      } else {
        var basis = self.basis(), s = self.distance * 0.0015;
        for (var k = 0; k < 3; k++) self.target[k] += (-dx * basis.x[k] + dy * basis.y[k]) * s;
      }
      self.draw();
    });
    c.addEventListener("pointerup", function () { last = null; });
    c.addEventListener("wheel", function (e) {
      e.preventDefault();
      self.distance *= Math.exp(0.0015 * e.deltaY);
      self.draw();
    }, { passive: false });
    c.addEventListener("dblclick", function () { self.preset("close"); });
  };

  Viewer.prototype.eyePosition = function () {
    var ce = Math.cos(this.elevation);
    return [this.target[0] + this.distance * ce * Math.sin(this.azimuth),
      this.target[1] + this.distance * Math.sin(this.elevation),
      this.target[2] + this.distance * ce * Math.cos(this.azimuth)];
  };
  Viewer.prototype.basis = function () {
    var z = norm(sub(this.eyePosition(), this.target)), x = norm(cross([0, 1, 0], z));
    return { x: x, y: cross(z, x) };
  };

  Viewer.prototype.resize = function () {
    var ratio = window.devicePixelRatio || 1, w = this.canvas.clientWidth || 640;
    var h = this.canvas.clientHeight || 420;
    this.canvas.width = Math.round(w * ratio);
    this.canvas.height = Math.round(h * ratio);
    this.draw();
  };

  Viewer.prototype.draw = function () {
    var gl = this.gl, self = this;
    if (!gl) return;
    gl.viewport(0, 0, this.canvas.width, this.canvas.height);
    gl.clearColor(0.965, 0.97, 0.98, 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    gl.enable(gl.DEPTH_TEST);
    var view = lookAt(this.eyePosition(), this.target, [0, 1, 0]);
    var proj = perspective(0.7, this.canvas.width / Math.max(this.canvas.height, 1),
      Math.max(this.distance * 0.01, 0.005), this.distance * 50 + 20);
    var ratio = window.devicePixelRatio || 1;
    function bind(program, L) {
      gl.useProgram(program);
      gl.uniformMatrix4fv(gl.getUniformLocation(program, "uView"), false, view);
      gl.uniformMatrix4fv(gl.getUniformLocation(program, "uProj"), false, proj);
      var names = [["aPos", L.posBuf], ["aColor", L.colBuf], ["aNormal", L.nrmBuf]];
      names.forEach(function (n) {
        var loc = gl.getAttribLocation(program, n[0]);
        if (loc < 0 || !n[1]) return;
        gl.bindBuffer(gl.ARRAY_BUFFER, n[1]);
        gl.enableVertexAttribArray(loc);
        gl.vertexAttribPointer(loc, 3, gl.FLOAT, false, 0, 0);
      });
    }
    [this.floor].concat(this.layers).forEach(function (L) {
      if (!L.visible) return;
      if (L.mode === 4) {
        bind(self.meshProgram, L);
        gl.drawArrays(gl.TRIANGLES, 0, L.count);
      } else {
        bind(self.pointProgram, L);
        gl.uniform1f(gl.getUniformLocation(self.pointProgram, "uSize"), 6 * ratio);
        gl.uniform1f(gl.getUniformLocation(self.pointProgram, "uRound"), L.mode === 0 ? 1 : 0);
        gl.drawArrays(L.mode === 0 ? gl.POINTS : gl.LINES, 0, L.count);
      }
    });
  };

  /** Share of canvas pixels that differ from the background colour (for checks). */
  Viewer.prototype.drawnFraction = function () {
    var gl = this.gl, w = this.canvas.width, h = this.canvas.height;
    this.draw();
    var px = new Uint8Array(w * h * 4), n = 0;
    gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, px);
    for (var i = 0; i < px.length; i += 4)
      if (Math.abs(px[i] - 246) + Math.abs(px[i + 1] - 247) + Math.abs(px[i + 2] - 250) > 12) n++;
    return n / (w * h);
  };

  function mountAll() {
    var scenes = window.CH_SCENES || {}, legend = window.CH_LEGEND || {};
    var nodes = document.querySelectorAll(".ch-viewer[data-scene]");
    window.CH_VIEWERS = [];
    Array.prototype.forEach.call(nodes, function (el) {
      var data = scenes[el.getAttribute("data-scene")];
      if (!data) {
        el.textContent = "3D scene data missing: scenes/" + el.getAttribute("data-scene") + ".js";
        el.className += " ch-viewer-error";
        return;
      }
      try {
        window.CH_VIEWERS.push(new Viewer(el, parseGLB(base64Bytes(data)), legend));
      } catch (err) {
        el.textContent = "3D view unavailable: " + err.message;
        el.className += " ch-viewer-error";
      }
    });
  }

  window.ContactHandoverViewer = { parseGLB: parseGLB, Viewer: Viewer, mountAll: mountAll };
  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", mountAll);
  else mountAll();
})();
