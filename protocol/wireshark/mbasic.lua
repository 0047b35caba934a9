-- Wireshark / tshark dissector for the mbasic feature point stream (docs/protocol.md).
-- The stream is RTP with a dynamic payload type (96 by default) on a UDP port the user
-- picks, so tell Wireshark the port is RTP:
--   tshark -X lua_script:protocol/wireshark/mbasic.lua -d udp.port==5004,rtp -r capture.pcapng
-- Preferences: mbasic.payload_type (default 96).
-- It decodes the payload header of every frame and, for key frames, every coordinate.
-- Predicted frames are entropy coded: their coordinates need the decoder's state, so only
-- their header is shown. Sealed (authenticated) streams show as ciphertext.

local mbasic = Proto("mbasic", "mbasic feature point stream")

local POINT_NAMES = {
  "brow_r_outer", "brow_l_outer", "brow_r_mid", "brow_l_mid", "brow_r_inner", "brow_l_inner",
  "eye_r_outer", "eye_l_outer", "eye_r_inner", "eye_l_inner",
  "lid_r_upper", "lid_l_upper", "lid_r_lower", "lid_l_lower",
  "nostril_r", "nostril_l",
  "mouth_r", "mouth_l", "lip_upper_r", "lip_upper_l", "lip_lower_r", "lip_lower_l",
  "chin",
}
-- Profile 1: the lip contour's 16 places (ids 23..38).
for k = 1, 8 do POINT_NAMES[23 + k] = "lip_contour_upper_" .. k end
for k = 1, 8 do POINT_NAMES[31 + k] = "lip_contour_lower_" .. k end
-- The eyes' extension (profile bit 1): the irises (ids 39, 40).
POINT_NAMES[40] = "iris_r"
POINT_NAMES[41] = "iris_l"
-- The profile's bits are extensions: bit 0 the lip contour, bit 1 the eyes. The mask has a bit
-- per point of the profile, in the profile's order (the irises after the chin without the contour).
local MASK_BITS = { [0] = 23, [1] = 39, [2] = 25, [3] = 41 }
local function has_contour(profile) return profile % 2 == 1 end
local function has_eyes(profile) return profile >= 2 end
-- The id (0-based) of the mask's bit i.
local function wire_point(profile, i)
  if i < 23 or has_contour(profile) then return i end
  return i + 16
end
local FRAME_TYPES = { [0] = "key", [1] = "predicted", [2] = "reserved", [3] = "reserved" }

local f = mbasic.fields
f.version = ProtoField.uint8("mbasic.version", "Version")
f.profile = ProtoField.uint8("mbasic.profile", "Profile", base.DEC, { [0] = "feature points", [1] = "feature points and lip contour",
  [2] = "feature points and eyes", [3] = "feature points, lip contour and eyes" })
f.frame_type = ProtoField.uint8("mbasic.frame_type", "Frame type", base.DEC, FRAME_TYPES)
f.mask_present = ProtoField.bool("mbasic.mask_present", "Validity mask present")
f.frame_number = ProtoField.uint8("mbasic.frame_number", "Frame number")
f.reference = ProtoField.uint8("mbasic.reference", "Reference frame")
f.timestamp = ProtoField.uint32("mbasic.timestamp", "Capture timestamp (90 kHz)")
f.quant_step = ProtoField.double("mbasic.quant_step_px", "Quantization step (px)")
f.valid_mask = ProtoField.uint32("mbasic.valid_mask", "Validity mask (points 0-22)", base.HEX)
f.contour_mask = ProtoField.uint16("mbasic.contour_mask", "Lip contour validity (points 23-38)", base.HEX)
f.iris_mask = ProtoField.uint8("mbasic.iris_mask", "Iris validity (points 39-40)", base.HEX)
f.point_count = ProtoField.uint8("mbasic.point_count", "Valid points")
f.origin_x = ProtoField.int32("mbasic.origin_x", "Origin x (quanta)")
f.origin_y = ProtoField.int32("mbasic.origin_y", "Origin y (quanta)")
f.width_x = ProtoField.uint8("mbasic.width_x", "Bits per x")
f.width_y = ProtoField.uint8("mbasic.width_y", "Bits per y")
f.point = ProtoField.string("mbasic.point", "Point")
f.coords = ProtoField.string("mbasic.coords", "Coordinates")
f.body_bytes = ProtoField.uint16("mbasic.body_bytes", "Entropy-coded body (bytes)")
f.key_shift = ProtoField.uint8("mbasic.key_shift", "Key frame residuals' raw low bits (version 2)")

local e_malformed = ProtoExpert.new("mbasic.malformed", "Malformed mbasic payload", expert.group.MALFORMED, expert.severity.ERROR)
mbasic.experts = { e_malformed }

mbasic.prefs.payload_type = Pref.uint("RTP payload type", 96, "Dynamic RTP payload type of the stream")

-- A bit reader over the payload bytes, MSB first; reading past the end sets `bad`.
local function bit_reader(tvb)
  local r = { pos = 0, len = tvb:len() * 8, bad = false, tvb = tvb }
  function r:get(n)
    if n == 0 then return 0 end
    if self.pos + n > self.len then
      self.bad = true
      return 0
    end
    local v = 0
    for _ = 1, n do
      local byte = self.tvb(math.floor(self.pos / 8), 1):uint()
      local bit = bit32.band(bit32.rshift(byte, 7 - self.pos % 8), 1)
      v = v * 2 + bit
      self.pos = self.pos + 1
    end
    return v
  end
  return r
end

local function popcount(m)
  local c = 0
  while m > 0 do
    c = c + m % 2
    m = math.floor(m / 2)
  end
  return c
end

local function bit_set(m, i)
  return math.floor(m / 2 ^ i) % 2 == 1
end

-- The mask's fields: the 23 points' bits, and the extensions' bits apart.
local function add_mask(t, range, mask, profile)
  t:add(f.valid_mask, range, mask % 2 ^ 23)
  if has_contour(profile) then t:add(f.contour_mask, range, math.floor(mask / 2 ^ 23) % 2 ^ 16) end
  if has_eyes(profile) then t:add(f.iris_mask, range, math.floor(mask / 2 ^ (MASK_BITS[profile] - 2))) end
  t:add(f.point_count, range, popcount(mask))
end

local function sign24(v)
  if v >= 0x800000 then return v - 0x1000000 end
  return v
end

function mbasic.dissector(tvb, pinfo, tree)
  pinfo.cols.protocol = "MBASIC"
  local t = tree:add(mbasic, tvb(), "mbasic feature point frame")
  local r = bit_reader(tvb)
  local version, profile = r:get(2), r:get(2)
  -- Version 1: type(2) mask_present(1) reserved(1) frame number(8); version 2: type(1)
  -- mask_present(1) frame number(2), 8 bits in all.
  local ftype, mask_present, reserved, number, modulus = 0, 0, 0, 0, 256
  if version == 2 then
    ftype, mask_present, number, modulus = r:get(1), r:get(1), r:get(2), 4
  else
    ftype, mask_present, reserved, number = r:get(2), r:get(1), r:get(1), r:get(8)
  end
  if r.bad then
    t:add_proto_expert_info(e_malformed, "payload shorter than its header")
    return
  end
  local fixed = r.pos / 8  -- bytes of fixed fields: 2 (version 1) or 1 (version 2)
  t:add(f.version, tvb(0, 1), version)
  t:add(f.profile, tvb(0, 1), profile)
  t:add(f.frame_type, tvb(0, 1), ftype)
  t:add(f.mask_present, tvb(0, 1), mask_present == 1)
  t:add(f.frame_number, tvb(fixed - 1, 1), number)
  if (version ~= 1 and version ~= 2) or profile > 3 or ftype > 1 or reserved ~= 0 or (ftype == 0 and mask_present ~= 1) then
    t:add_proto_expert_info(e_malformed, "header breaks rules R2-R5")
    return
  end
  if ftype == 1 then
    t:add(f.reference, tvb(fixed - 1, 1), (number + modulus - 1) % modulus)
  end
  local mask
  if ftype == 0 then
    local ts = r:get(32)
    local q64 = r:get(8)
    mask = r:get(MASK_BITS[profile])
    if r.bad or q64 == 0 then
      t:add_proto_expert_info(e_malformed, "key frame header truncated or quantization step 0")
      return
    end
    t:add(f.timestamp, tvb(fixed, 4), ts)
    t:add(f.quant_step, tvb(fixed + 4, 1), q64 / 64)
    local mask_bytes = math.ceil((8 * fixed + 40 + MASK_BITS[profile]) / 8) - (fixed + 5)
    add_mask(t, tvb(fixed + 5, mask_bytes), mask, profile)
    local parts = {}
    if mask ~= 0 and version == 2 then
      -- Version 2 codes the points against a face template with the arithmetic coder: the
      -- dissector shows the fields, not the coordinates (the codec's decoder does).
      local shift = r:get(4)
      if r.bad or shift > 12 then
        t:add_proto_expert_info(e_malformed, "key frame shift missing or over 12 (R8)")
        return
      end
      t:add(f.key_shift, tvb(math.floor((r.pos - 4) / 8), 1), shift)
      local body_start = math.floor(r.pos / 8)
      t:add(f.body_bytes, tvb(math.min(body_start, tvb:len() - 1)), tvb:len() - body_start)
      pinfo.cols.info = string.format("mbasic key frame %d, %d points (version 2)", number, popcount(mask))
      return
    end
    if mask ~= 0 then
      local ox, oy = sign24(r:get(24)), sign24(r:get(24))
      local wx, wy = r:get(5), r:get(5)
      if wx > 24 or wy > 24 then
        t:add_proto_expert_info(e_malformed, "coordinate width over 24 bits (R8)")
        return
      end
      local at = math.floor((8 * fixed + 40 + MASK_BITS[profile]) / 8)
      t:add(f.origin_x, tvb(at, 3), ox)
      t:add(f.origin_y, tvb(at + 3, 3), oy)
      t:add(f.width_x, tvb(at + 6, 1), wx)
      t:add(f.width_y, tvb(at + 6, 1), wy)
      for i = 0, MASK_BITS[profile] - 1 do
        if bit_set(mask, i) then
          local x = (ox + r:get(wx)) * q64 / 64
          local y = (oy + r:get(wy)) * q64 / 64
          local text = string.format("%s:%.6f,%.6f", POINT_NAMES[wire_point(profile, i) + 1], x, y)
          parts[#parts + 1] = text
          t:add(f.point, tvb(math.min(math.floor(r.pos / 8), tvb:len() - 1), 1), text)
        end
      end
    end
    if r.bad then
      t:add_proto_expert_info(e_malformed, "key frame truncated (R1)")
      return
    end
    if math.floor((r.pos + 7) / 8) ~= tvb:len() then
      t:add_proto_expert_info(e_malformed, "key frame length does not match its fields (R11)")
      return
    end
    t:add(f.coords, tvb(), table.concat(parts, ";"))
    pinfo.cols.info = string.format("mbasic key frame %d, %d points", number, popcount(mask))
  else
    if mask_present == 1 then
      mask = r:get(MASK_BITS[profile])
      if r.bad then
        t:add_proto_expert_info(e_malformed, "predicted frame mask truncated (R1)")
        return
      end
      add_mask(t, tvb(fixed, math.ceil((8 * fixed + MASK_BITS[profile]) / 8) - fixed), mask, profile)
    end
    local body_start = math.floor(r.pos / 8)
    t:add(f.body_bytes, tvb(body_start), tvb:len() - body_start)
    pinfo.cols.info = string.format("mbasic predicted frame %d (refers to %d)%s", number, (number + modulus - 1) % modulus,
      mask and string.format(", %d points", popcount(mask)) or "")
  end
end

local rtp_pt = DissectorTable.get("rtp.pt")
rtp_pt:add(mbasic.prefs.payload_type, mbasic)
function mbasic.prefs_changed()
  rtp_pt:add(mbasic.prefs.payload_type, mbasic)
end
