-- tau_player.lua: plays one vehicle's gcs-tau legs on board ArduPilot (docs/onboard.md).
--
-- Two parts in one file:
--   P (pure): the legs file's hash and parser, and the state of the plan at a mission time,
--     exactly the formulas of docs/plan-format.md and gcs_tau/core/trajectory.py
--     (stop and pass legs; tau-G, tau-J, tau-H; delayed starts; any number of legs);
--   P.glue(env): the vehicle side, given ArduPilot's bindings (or a test's fakes) in env:
--     reads the legs file, waits for the start file, then at 50 Hz while the mode is GUIDED
--     commands position, velocity and acceleration in the vehicle's LOCAL_NED; stops for good
--     as soon as the mode is not GUIDED after the start, and after the plan's end.
-- On ArduPilot (globals vehicle, millis, gcs, Vector3f present) the file runs the glue;
-- elsewhere it returns P, so a test loads it in any Lua 5.3/5.4 interpreter.
-- Lua 5.3/5.4 only: integers, bitwise operators, no bit32. Works with 32-bit integers and
-- floats (ArduPilot's build) as with 64-bit ones (a desktop Lua).

local P = {}

P.FORMAT = "gcs-tau-legs"
P.VERSION = 1
P.START_FORMAT = "gcs-tau-start"
P.LEGS_FILES = { "scripts/tau_legs.txt", "APM/scripts/tau_legs.txt" }
P.START_FILES = { "scripts/tau_start.txt", "APM/scripts/tau_start.txt" }
P.GUIDED = 4            -- ArduCopter's GUIDED mode number
P.PERIOD_MS = 20        -- 50 Hz while playing
P.POLL_MS = 1000        -- legs and start files looked for once a second
P.HASH_CHUNK = 300      -- bytes hashed per call while loading (ArduPilot bounds a call's VM instructions)
P.PARSE_LEGS = 6        -- legs parsed per call while loading
P.HOLD_S = 1.0          -- the goal is commanded this long after the end, then the player is done
P.LATE_MS = 500         -- a start read later than this after its time is refused (the plan would jump)
P.MAX_LEGS = 400
P.LINK_LOSS = "continue"  -- no GCS seen for LINK_LOSS_MS while playing: fly on (the plan is certified), hold, or land
P.LINK_LOSS_MS = 3000
P.LINK_LOSS_POLICIES = { continue = true, hold = true, land = true }
P.LAND = 9              -- ArduCopter's LAND mode number

local sin, byte, fmt = math.sin, string.byte, string.format
local TWO_PI = 2.0 * math.pi
local HUGE = math.huge

-- ------------------------------------------------------------------ the hash (FNV-1a, 32 bits)
-- h = 0x811c9dc5; per byte h = ((h ~ byte) * 0x01000193) mod 2^32. Hex literals wrap, so this is
-- the same with 32-bit Lua integers (multiplication wraps) as with 64-bit ones (the mask).
local FNV_OFFSET, FNV_PRIME, MASK32 = 0x811C9DC5, 0x01000193, 0xFFFFFFFF

--- FNV-1a of bytes i..j of s (default: all), continuing from h (default: the offset basis).
function P.fnv1a32(s, h, i, j)
  h = h or FNV_OFFSET
  for q = i or 1, j or #s do
    h = ((h ~ byte(s, q)) * FNV_PRIME) & MASK32
  end
  return h
end

--- 8 lower-case hex digits.
function P.hex(h)
  return fmt("%08x", h & MASK32)
end

-- ------------------------------------------------------------------ the legs file
local LAW_K_MAX = { ["tau-h"] = 1.0, ["tau-g"] = 0.5, ["tau-j"] = 0.5 }
local K_FLOOR = 1e-3

local function words(line)
  local w = {}
  for x in string.gmatch(line, "%S+") do w[#w + 1] = x end
  return w
end

local function finite(w, where)
  local x = tonumber(w)
  if x == nil or x ~= x or x == HUGE or x == -HUGE then
    return nil, where .. ": expected a finite number, got '" .. string.sub(tostring(w), 1, 30) .. "'"
  end
  return x + 0.0
end

local function numbers(w, first, n, where)
  if #w - first + 1 ~= n then
    return nil, fmt("%s: expected %d numbers, got %d", where, n, #w - first + 1)
  end
  local out = {}
  for q = first, #w do
    local x, err = finite(w[q], where)
    if x == nil then return nil, err end
    out[#out + 1] = x
  end
  return out
end

--- Split a legs file into its payload and the hash its last line states (nil, message if absent).
function P.split(text)
  if type(text) ~= "string" then return nil, "tau legs: no text" end
  local payload, want = string.match(text, "^(.*\n)fnv1a32 (%x%x%x%x%x%x%x%x)\n$")
  if payload == nil then
    return nil, "tau legs: last line: expected 'fnv1a32 <8 hex digits>' (file cut short?)"
  end
  return payload, want
end

--- A parser of a legs file that works in steps: step(n) reads the header (first call) and up to
-- n legs, and returns false while legs are left, the plan table when done, or nil and a message
-- naming the line. h: the FNV-1a of the payload if already computed (the glue hashes in chunks).
-- ArduPilot bounds the VM instructions of one script call, so the glue parses a few legs a call.
function P.parser(text, h)
  local payload, want = P.split(text)
  if payload == nil then return function() return nil, want end end
  local got = P.hex(h or P.fnv1a32(payload))
  if got ~= want then
    local msg = "tau legs: hash does not match: the file says " .. want .. ", its contents hash to " .. got .. " (corrupted or edited)"
    return function() return nil, msg end
  end
  local pos, lineno, plan, n = 1, 0, nil, nil
  local function nextline()
    local e = string.find(payload, "\n", pos, true)
    if e == nil then return nil end
    local line = string.sub(payload, pos, e - 1)
    pos, lineno = e + 1, lineno + 1
    return line
  end
  local function bad(msg) return nil, fmt("tau legs: line %d: %s", lineno, msg) end

  local function header()
    local w = words(nextline() or "")
    if #w ~= 2 or w[1] ~= P.FORMAT or w[2] ~= tostring(P.VERSION) then
      return bad("expected '" .. P.FORMAT .. " " .. P.VERSION .. "'")
    end
    w = words(nextline() or "")
    if #w ~= 2 or w[1] ~= "vehicle" then return bad("expected 'vehicle <id>'") end
    local p = { vehicle = w[2], hash = got, legs = {} }
    w = words(nextline() or "")
    if #w ~= 2 or w[1] ~= "via_mode" or (w[2] ~= "stop" and w[2] ~= "pass") then
      return bad("expected 'via_mode stop' or 'via_mode pass'")
    end
    p.mode = w[2]
    w = words(nextline() or "")
    if w[1] ~= "frame" then return bad("expected 'frame' and 12 numbers") end
    local fr, err = numbers(w, 2, 12, fmt("tau legs: line %d (frame)", lineno))
    if fr == nil then return nil, err end
    p.M = { fr[1], fr[2], fr[3], fr[4], fr[5], fr[6], fr[7], fr[8], fr[9] }
    p.B = { fr[10], fr[11], fr[12] }
    w = words(nextline() or "")
    n = (#w == 2 and w[1] == "legs") and math.tointeger(tonumber(w[2])) or nil
    if n == nil or n < 1 or n > P.MAX_LEGS then return bad("expected 'legs <1-" .. P.MAX_LEGS .. ">'") end
    return p
  end

  local function leg(line)
    local w = words(line)
    local where = fmt("tau legs: line %d (leg %d)", lineno, #plan.legs + 1)
    local kmax = LAW_K_MAX[w[2] or ""]
    if w[1] ~= "leg" or kmax == nil then return nil, where .. ": expected 'leg tau-h|tau-g|tau-j' and 11 numbers" end
    local x, err = numbers(w, 3, 11, where)
    if x == nil then return nil, err end
    if not (x[2] > 0.0) then return nil, where .. ": duration must be > 0 s" end
    local l = { law = w[2], t0 = x[1], T = x[2], t1 = x[1] + x[2],
                start = { x[3], x[4], x[5] }, goal = { x[6], x[7], x[8] }, k = { x[9], x[10], x[11] }, nd = {} }
    for a = 1, 3 do
      local k = l.k[a]
      if not (k >= K_FLOOR and (k < kmax or (kmax == 1.0 and k == 1.0))) then
        return nil, fmt("%s: k = %.17g outside the admissible range of %s", where, k, l.law)
      end
      l.nd[a] = -(l.goal[a] - l.start[a])
    end
    return l
  end

  return function(budget)
    if plan == nil then
      local p, err = header()
      if p == nil then return nil, err end
      plan = p
    end
    for _ = 1, budget do
      if #plan.legs == n then break end
      local line = nextline()
      if line == nil then return nil, fmt("tau legs: 'legs %d' but %d leg lines", n, #plan.legs) end
      local l, err = leg(line)
      if l == nil then return nil, err end
      plan.legs[#plan.legs + 1] = l
    end
    if #plan.legs < n then return false end
    local extra = 0
    while nextline() ~= nil do extra = extra + 1 end
    if extra > 0 then return nil, fmt("tau legs: 'legs %d' but %d leg lines", n, n + extra) end
    plan.t_end = plan.legs[#plan.legs].t1
    return plan
  end
end

--- Parse a whole legs file at once: the plan table, or nil and a message naming the line.
function P.parse(text, h)
  return P.parser(text, h)(P.MAX_LEGS)
end

-- ------------------------------------------------------------------ the tau laws (core/tau.py)
-- a - sin(a) = a^3 (1/3! - a^2/5! + ... - a^12/15!): the coefficients, highest power first
local SERIES = {}
for n = 15, 3, -2 do
  local f = 1.0
  for q = 2, n do f = f * q end
  SERIES[#SERIES + 1] = ((((n - 3) // 2) % 2 == 0) and 1.0 or -1.0) / f
end

local function a_minus_sin(a)
  local x2, acc = a * a, 0.0
  for q = 1, #SERIES do acc = acc * x2 + SERIES[q] end
  return acc * x2 * a
end

--- The normalised intrinsic gap u(s) and its s-derivatives, s in [0, 1].
function P.intrinsic(law, s)
  if law == "tau-g" then
    return (1.0 - s) * (1.0 + s), -2.0 * s, -2.0
  elseif law == "tau-j" then
    return (1.0 - s) * (1.0 + s + s * s), -3.0 * s * s, -6.0 * s
  end
  local low = s < 0.5
  local a = TWO_PI * (low and s or (1.0 - s))
  local sa = sin(a)
  local u
  if low then
    u = sa / TWO_PI + (1.0 - s)
  elseif a < 0.5 then
    u = a_minus_sin(a) / TWO_PI
  else
    u = (a - sa) / TWO_PI
  end
  local h = sin(0.5 * a)
  return u, -2.0 * (h * h), low and -TWO_PI * sa or TWO_PI * sa
end

--- The coupled gap g = u^(1/k) and its s-derivatives, from u and its derivatives.
function P.coupled(law, u, du, ddu, k)
  local n = 1.0 / k
  local p1 = u ^ (n - 1.0)
  local inv_u = (u > 0.0) and 1.0 / u or 0.0
  local ddg
  if law == "tau-h" then
    ddg = (n * p1) * ((n - 1.0) * (du * du * inv_u) + ddu)
  else
    local p2 = p1 * inv_u
    if not (u > 0.0) then p2 = (n > 2.0) and 0.0 or ((n == 2.0) and 1.0 or HUGE) end
    ddg = (n * p2) * ((n - 1.0) * (du * du) + u * ddu)
  end
  return u * p1, (n * du) * p1, ddg
end

--- One leg's state at mission time t into out[1..9] (p, v, a; mission frame).
function P.leg_state(leg, t, out)
  local s = (t - leg.t0) / leg.T
  if t >= leg.t1 then s = 1.0 end
  if s >= 1.0 then
    for a = 1, 3 do out[a], out[a + 3], out[a + 6] = leg.goal[a], 0.0, 0.0 end
    return out
  end
  if t < leg.t0 then
    for a = 1, 3 do out[a], out[a + 3], out[a + 6] = leg.start[a], 0.0, 0.0 end
    return out
  end
  local u, du, ddu = P.intrinsic(leg.law, s > 0.0 and s or 0.0)
  local T = leg.T
  for a = 1, 3 do
    local g, dg, ddg = P.coupled(leg.law, u, du, ddu, leg.k[a])
    local nd = leg.nd[a]
    out[a] = g * nd + leg.goal[a]
    out[a + 3] = dg * (nd / T)
    out[a + 6] = ddg * (nd / (T * T))
    if t <= leg.t0 then out[a], out[a + 3] = leg.start[a], 0.0 end
  end
  return out
end

local tmp, tmp2 = {}, {}

--- The plan's state at mission time t into out[1..9] (mission frame): stop legs in turn, pass
-- legs summed (the owner, the first leg not finished, plus the next one's progress).
function P.state(plan, t, out)
  local legs = plan.legs
  local m = #legs
  if m == 1 then return P.leg_state(legs[1], t, out) end
  if plan.mode == "stop" then
    local i = 1
    for j = 2, m do
      if legs[j].t0 <= t then i = j else break end
    end
    return P.leg_state(legs[i], t, out)
  end
  local owner = 1
  for j = 1, m - 1 do
    if legs[j].t1 <= t then owner = j + 1 else break end
  end
  P.leg_state(legs[owner], t, out)
  if owner < m then
    local nxt = legs[owner + 1]
    P.leg_state(nxt, t, tmp)
    for a = 1, 3 do
      out[a] = out[a] + (tmp[a] - nxt.start[a])
      out[a + 3] = out[a + 3] + tmp[a + 3]
      out[a + 6] = out[a + 6] + tmp[a + 6]
    end
  end
  return out
end

--- The plan's state at mission time t in the vehicle's LOCAL_NED into out[1..9]: ned = M x + b.
function P.state_ned(plan, t, out)
  local x = P.state(plan, t, tmp2)
  local M, B = plan.M, plan.B
  for r = 0, 2 do
    local m1, m2, m3 = M[3 * r + 1], M[3 * r + 2], M[3 * r + 3]
    out[r + 1] = x[1] * m1 + x[2] * m2 + x[3] * m3 + B[r + 1]
    out[r + 4] = x[4] * m1 + x[5] * m2 + x[6] * m3
    out[r + 7] = x[7] * m1 + x[8] * m2 + x[9] * m3
  end
  return out
end

--- The start file: 'gcs-tau-start 1', 'hash <the legs' hash>', 'start_ms <the vehicle's millis() at mission time 0>',
-- optionally 'link_loss continue|hold|land <ms>' (what to do when no GCS was seen for that long; default continue, 3000).
-- Returns start_ms, policy, timeout_ms (or nil and a message).
function P.parse_start(text, hash)
  if type(text) ~= "string" then return nil, "tau start: no text" end
  local v, h, ms, rest = string.match(text, "^gcs%-tau%-start (%d+)\nhash (%x+)\nstart_ms (%d+)\n(.*)$")
  local policy, after = P.LINK_LOSS, P.LINK_LOSS_MS
  if v == tostring(P.VERSION) and rest ~= "" then
    local pol, lms = string.match(rest, "^link_loss (%a+) (%d+)\n$")
    if pol == nil or P.LINK_LOSS_POLICIES[pol] == nil then v = nil else policy, after = pol, math.tointeger(tonumber(lms)) end
  end
  if v ~= tostring(P.VERSION) then
    return nil, "tau start: expected 'gcs-tau-start 1', 'hash <8 hex>', 'start_ms <integer>' [, 'link_loss continue|hold|land <ms>']"
  end
  if h ~= hash then return nil, "tau start: for legs " .. h .. ", but the legs loaded are " .. hash end
  local start = math.tointeger(tonumber(ms))
  if start == nil or after == nil then return nil, "tau start: start_ms out of range" end
  return start, policy, after
end

-- ------------------------------------------------------------------ the vehicle glue
-- env: vehicle, millis, gcs, Vector3f (ArduPilot's bindings or fakes), read_file(path) -> text|nil,
-- legs_files, start_files (paths tried in turn). Returns a table whose update() is the callback.
function P.glue(env)
  local G = { state = "load", plan = nil, start_ms = nil, said = nil }
  local out = {}
  local pos, vel, acc = env.Vector3f(), env.Vector3f(), env.Vector3f()
  local text, payload, hash, at, parse, refused

  local function say(sev, msg)  -- STATUSTEXT; ArduPilot sends a text past 50 characters in chunks (id, chunk_seq)
    if msg ~= G.said then env.gcs:send_text(sev, (string.sub(msg, 1, 3) == "tau") and msg or ("tau: " .. msg)) end
    G.said = msg
  end
  local function read_first(paths)
    for q = 1, #paths do
      local s = env.read_file(paths[q])
      if s ~= nil then return s end
    end
    return nil
  end
  local function now_ms() return env.millis():toint() end
  local function stop(msg)
    say(6, msg)
    G.state = "stopped"
  end
  -- ms since a GCS (SYSID_MYGCS) was last seen, when longer than the start file's link_loss time; else nil
  local function link_lost()
    if env.gcs.last_seen == nil then return nil end
    local seen = env.gcs:last_seen():toint()
    local since = now_ms() - seen
    if seen > 0 and since > (G.link_loss_ms or P.LINK_LOSS_MS) then return since end
    return nil
  end

  local function load()
    if parse ~= nil then  -- hashed: a few legs a call
      local plan, err = parse(P.PARSE_LEGS)
      if plan == false then return P.PERIOD_MS end
      parse = nil
      if plan == nil then say(3, err); return P.POLL_MS end
      G.plan = plan
      G.state = "wait"
      say(6, fmt("%s %d %s legs hash %s", plan.vehicle, #plan.legs, plan.mode, plan.hash))
      return P.POLL_MS
    end
    if text == nil then
      text = read_first(env.legs_files)
      if text == nil then say(4, "no legs file yet"); return P.POLL_MS end
      local want
      payload, want = P.split(text)
      if payload == nil then say(3, want); text = nil; return P.POLL_MS end
      hash, at = nil, 1
    end
    local j = math.min(at + P.HASH_CHUNK - 1, #payload)
    hash = P.fnv1a32(payload, hash, at, j)
    at = j + 1
    if at > #payload then
      parse = P.parser(text, hash)
      text, payload = nil, nil
    end
    return P.PERIOD_MS
  end

  local function wait()
    if G.start_ms == nil then
      local start, err, after = P.parse_start(read_first(env.start_files), G.plan.hash)
      if start == nil then
        if err ~= "tau start: no text" then say(3, err) end
        return P.POLL_MS
      end
      local late = now_ms() - start
      if late > P.LATE_MS then
        say(3, fmt("tau start: start_ms %d already past: refused", start))
        return P.POLL_MS
      end
      G.start_ms, G.link_loss, G.link_loss_ms = start, err, after
      say(6, fmt("start at %d ms, hash %s", start, G.plan.hash))
    end
    local left = G.start_ms - now_ms()
    if left > 0 then return math.max(1, math.min(left, P.POLL_MS)) end
    G.state = "play"
    return 0
  end

  local function play()
    local mode = env.vehicle:get_mode()
    if mode ~= P.GUIDED then stop(fmt("mode %d is not GUIDED: stopped", mode)); return nil end
    local t = (now_ms() - G.start_ms) / 1000.0
    if t > G.plan.t_end + P.HOLD_S then stop("done, hash " .. G.plan.hash); return nil end
    local o = P.state_ned(G.plan, t, out)
    local lost = link_lost()
    if lost and G.link_loss ~= "continue" then
      if G.link_loss == "land" then
        env.vehicle:set_mode(P.LAND)
        stop(fmt("no GCS for %d ms: landing (link_loss land)", lost))
        return nil
      end
      for a = 4, 9 do o[a] = 0.0 end  -- hold: the plan's position now, at rest; the vehicle keeps it
      G.state = "stopped"
      say(4, fmt("no GCS for %d ms: holding (link_loss hold)", lost))
    elseif lost and not G.lost_said then
      G.lost_said = true
      say(4, fmt("no GCS for %d ms: flying the plan on (link_loss continue)", lost))
    elseif not lost and G.lost_said then
      G.lost_said = false
      say(6, "GCS seen again")
    end
    pos:x(o[1]); pos:y(o[2]); pos:z(o[3])
    vel:x(o[4]); vel:y(o[5]); vel:z(o[6])
    acc:x(o[7]); acc:y(o[8]); acc:z(o[9])
    if not env.vehicle:set_target_posvelaccel_NED(pos, vel, acc, false, 0, false, 0, false) then
      if not refused then say(4, "set_target_posvelaccel_NED refused") end
      refused = true
    end
    if G.state == "stopped" then return nil end
    return P.PERIOD_MS
  end

  function G.update()
    local delay
    if G.state == "load" then delay = load()
    elseif G.state == "wait" then delay = wait()
    end
    if G.state == "play" then delay = play() end
    if delay == nil then return end
    return G.update, delay
  end
  return G
end

-- ------------------------------------------------------------------ entry
local function read_file(path)
  local f = io.open(path, "rb")
  if f == nil then return nil end
  local s = f:read("a")
  f:close()
  return s
end

if vehicle ~= nil and millis ~= nil and gcs ~= nil and Vector3f ~= nil then
  local G = P.glue({ vehicle = vehicle, millis = millis, gcs = gcs, Vector3f = Vector3f, read_file = read_file,
                     legs_files = P.LEGS_FILES, start_files = P.START_FILES })
  gcs:send_text(6, "tau: player loaded")
  return G.update, P.POLL_MS
end
return P
