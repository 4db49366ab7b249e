#pragma once
// CANopen application layer (CiA 301 v4.2) as far as the master needs it: pre-defined
// connection set (COB-IDs), NMT, SYNC, expedited SDO, EMCY, heartbeat, PDO mapping/packing.
// Everything here is constexpr/noexcept and allocation-free; RT-safe unless stated.
// Protocol codes live in one constexpr table each: wire value, name, text.
#include <linux/can.h>

#include <array>
#include <cstdint>
#include <initializer_list>
#include <optional>
#include <span>
#include <string_view>

namespace ff::drivers::canopen {

// ---- Pre-defined connection set, CiA 301 §7.3.5 (COB-ID = function code + node id) ---------
inline constexpr canid_t kNmt = 0x000;
inline constexpr canid_t kSync = 0x080;
inline constexpr canid_t kEmcyBase = 0x080;
inline constexpr std::array<canid_t, 4> kTpdoBase{0x180, 0x280, 0x380, 0x480};
inline constexpr std::array<canid_t, 4> kRpdoBase{0x200, 0x300, 0x400, 0x500};
inline constexpr canid_t kSdoTxBase = 0x580;  // server -> client (drive answers)
inline constexpr canid_t kSdoRxBase = 0x600;  // client -> server (master requests)
inline constexpr canid_t kHeartbeatBase = 0x700;

inline constexpr std::uint8_t kMaxNodeId = 127;
[[nodiscard]] constexpr bool valid_node_id(unsigned id) noexcept { return id >= 1 && id <= kMaxNodeId; }
[[nodiscard]] constexpr canid_t emcy_id(std::uint8_t node) noexcept { return kEmcyBase + node; }
[[nodiscard]] constexpr canid_t tpdo_id(unsigned n, std::uint8_t node) noexcept { return kTpdoBase[n] + node; }  // n = 0..3
[[nodiscard]] constexpr canid_t rpdo_id(unsigned n, std::uint8_t node) noexcept { return kRpdoBase[n] + node; }
[[nodiscard]] constexpr canid_t sdo_tx_id(std::uint8_t node) noexcept { return kSdoTxBase + node; }
[[nodiscard]] constexpr canid_t sdo_rx_id(std::uint8_t node) noexcept { return kSdoRxBase + node; }
[[nodiscard]] constexpr canid_t heartbeat_id(std::uint8_t node) noexcept { return kHeartbeatBase + node; }

// What a received 11-bit COB-ID is, from the master's point of view.
enum class CobKind : std::uint8_t { Nmt, Sync, Emcy, Tpdo, Rpdo, SdoTx, SdoRx, Heartbeat, Unknown };
struct CobInfo {
  CobKind kind = CobKind::Unknown;
  std::uint8_t node = 0;
  std::uint8_t pdo = 0;  // 0..3 for Tpdo/Rpdo
};
[[nodiscard]] constexpr CobInfo classify(canid_t id) noexcept {
  if ((id & (CAN_EFF_FLAG | CAN_RTR_FLAG | CAN_ERR_FLAG)) != 0U || id > CAN_SFF_MASK) return {};
  if (id == kNmt) return {CobKind::Nmt, 0, 0};
  if (id == kSync) return {CobKind::Sync, 0, 0};
  const auto node = static_cast<std::uint8_t>(id & 0x7FU);
  const canid_t fn = id & 0x780U;
  if (node == 0) return {};
  switch (fn) {
    case 0x080: return {CobKind::Emcy, node, 0};
    case 0x180: return {CobKind::Tpdo, node, 0};
    case 0x280: return {CobKind::Tpdo, node, 1};
    case 0x380: return {CobKind::Tpdo, node, 2};
    case 0x480: return {CobKind::Tpdo, node, 3};
    case 0x200: return {CobKind::Rpdo, node, 0};
    case 0x300: return {CobKind::Rpdo, node, 1};
    case 0x400: return {CobKind::Rpdo, node, 2};
    case 0x500: return {CobKind::Rpdo, node, 3};
    case 0x580: return {CobKind::SdoTx, node, 0};
    case 0x600: return {CobKind::SdoRx, node, 0};
    case 0x700: return {CobKind::Heartbeat, node, 0};
    default: return {};
  }
}

// ---- Little-endian helpers (CANopen is little-endian on the wire, CiA 301 §7.1.2) ----------
constexpr void put_le(std::uint8_t* p, std::uint64_t v, unsigned bytes) noexcept {
  for (unsigned i = 0; i < bytes; ++i) p[i] = static_cast<std::uint8_t>(v >> (8 * i));
}
[[nodiscard]] constexpr std::uint64_t get_le(const std::uint8_t* p, unsigned bytes) noexcept {
  std::uint64_t v = 0;
  for (unsigned i = 0; i < bytes; ++i) v |= std::uint64_t{p[i]} << (8 * i);
  return v;
}

// ---- NMT, CiA 301 §7.2.8.3.1: COB-ID 0, 2 bytes: command specifier, node id (0 = all) -------
enum class NmtCommand : std::uint8_t {
  Start = 0x01,
  Stop = 0x02,
  EnterPreOperational = 0x80,
  ResetNode = 0x81,
  ResetCommunication = 0x82,
};
[[nodiscard]] constexpr can_frame nmt_frame(NmtCommand cmd, std::uint8_t node) noexcept {
  can_frame f{};
  f.can_id = kNmt;
  f.len = 2;
  f.data[0] = static_cast<std::uint8_t>(cmd);
  f.data[1] = node;
  return f;
}

// ---- SYNC, CiA 301 §7.2.5: COB-ID 0x080; 0 bytes, or 1 byte counter 1..overflow (0x1019) ---
[[nodiscard]] constexpr can_frame sync_frame(std::uint8_t counter) noexcept {
  can_frame f{};
  f.can_id = kSync;
  f.len = counter == 0 ? 0 : 1;
  f.data[0] = counter;
  return f;
}

// ---- Heartbeat / NMT states, CiA 301 §7.2.8.3.2.2 ---------------------------------------------
struct CodeEntry {
  std::uint32_t value;
  std::string_view name;
  std::string_view text;
};
inline constexpr std::array<CodeEntry, 4> kHeartbeatStates{{
    {0x00, "boot_up", "Boot-up"},
    {0x04, "stopped", "Stopped"},
    {0x05, "operational", "Operational"},
    {0x7F, "pre_operational", "Pre-operational"},
}};
enum class NmtState : std::uint8_t { BootUp = 0x00, Stopped = 0x04, Operational = 0x05, PreOperational = 0x7F };
[[nodiscard]] constexpr const CodeEntry* find_code(std::span<const CodeEntry> table, std::uint32_t v) noexcept {
  for (const auto& e : table) {
    if (e.value == v) return &e;
  }
  return nullptr;
}
// Heartbeat frame: 1 byte, bit 7 reserved (toggle in node guarding), bits 0..6 the state.
[[nodiscard]] constexpr std::optional<NmtState> decode_heartbeat(const can_frame& f) noexcept {
  if (f.len != 1) return std::nullopt;
  const std::uint8_t s = f.data[0] & 0x7FU;
  if (find_code(kHeartbeatStates, s) == nullptr) return std::nullopt;
  return static_cast<NmtState>(s);
}
[[nodiscard]] constexpr can_frame heartbeat_frame(std::uint8_t node, NmtState s) noexcept {
  can_frame f{};
  f.can_id = heartbeat_id(node);
  f.len = 1;
  f.data[0] = static_cast<std::uint8_t>(s);
  return f;
}

// ---- SDO abort codes, CiA 301 §7.2.4.3.17 Table 22 -----------------------------------------
inline constexpr std::array<CodeEntry, 31> kSdoAborts{{
    {0x05030000, "toggle_bit", "Toggle bit not alternated"},
    {0x05040000, "timeout", "SDO protocol timed out"},
    {0x05040001, "bad_command", "Client/server command specifier not valid or unknown"},
    {0x05040002, "bad_block_size", "Invalid block size (block mode only)"},
    {0x05040003, "bad_sequence", "Invalid sequence number (block mode only)"},
    {0x05040004, "crc", "CRC error (block mode only)"},
    {0x05040005, "out_of_memory", "Out of memory"},
    {0x06010000, "unsupported_access", "Unsupported access to an object"},
    {0x06010001, "write_only", "Attempt to read a write only object"},
    {0x06010002, "read_only", "Attempt to write a read only object"},
    {0x06020000, "no_object", "Object does not exist in the object dictionary"},
    {0x06040041, "not_mappable", "Object cannot be mapped to the PDO"},
    {0x06040042, "pdo_too_long", "The number and length of the objects to be mapped would exceed PDO length"},
    {0x06040043, "incompatible_parameter", "General parameter incompatibility reason"},
    {0x06040047, "incompatible_internal", "General internal incompatibility in the device"},
    {0x06060000, "hardware", "Access failed due to a hardware error"},
    {0x06070010, "type_mismatch", "Data type does not match, length of service parameter does not match"},
    {0x06070012, "too_long", "Data type does not match, length of service parameter too high"},
    {0x06070013, "too_short", "Data type does not match, length of service parameter too low"},
    {0x06090011, "no_subindex", "Sub-index does not exist"},
    {0x06090030, "bad_value", "Invalid value for parameter (download only)"},
    {0x06090031, "value_too_high", "Value of parameter written too high (download only)"},
    {0x06090032, "value_too_low", "Value of parameter written too low (download only)"},
    {0x06090036, "max_below_min", "Maximum value is less than minimum value"},
    {0x060A0023, "no_resource", "Resource not available: SDO connection"},
    {0x08000000, "general", "General error"},
    {0x08000020, "cannot_store", "Data cannot be transferred or stored to the application"},
    {0x08000021, "local_control", "Data cannot be transferred or stored to the application because of local control"},
    {0x08000022, "device_state", "Data cannot be transferred or stored to the application because of the present device state"},
    {0x08000023, "no_dictionary", "Object dictionary dynamic generation fails or no object dictionary is present"},
    {0x08000024, "no_data", "No data available"},
}};
[[nodiscard]] constexpr std::string_view sdo_abort_text(std::uint32_t code) noexcept {
  const auto* e = find_code(kSdoAborts, code);
  return e != nullptr ? e->text : std::string_view{"Unknown SDO abort code"};
}

// ---- Expedited SDO, CiA 301 §7.2.4.3: byte 0 command specifier, 1..2 index LE, 3 sub-index,
// 4..7 data (LE; n = 4 - size unused bytes). Segmented/block transfer is not implemented:
// every object the master writes or reads is <= 4 bytes.
struct SdoRequest {
  std::uint16_t index = 0;
  std::uint8_t sub = 0;
  std::uint32_t value = 0;
  std::uint8_t size = 0;  // 1..4 bytes; 0 = size not indicated (upload response only)
};
// Every SDO frame: 8 bytes, the command specifier, the index and sub-index; data zero.
[[nodiscard]] constexpr can_frame sdo_frame(canid_t id, std::uint8_t command, std::uint16_t index, std::uint8_t sub) noexcept {
  can_frame f{};
  f.can_id = id;
  f.len = 8;
  f.data[0] = command;
  put_le(&f.data[1], index, 2);
  f.data[3] = sub;
  return f;
}
// Download (write) request: ccs = 1, e = 1, s = 1, n = 4 - size -> 0x23/0x27/0x2B/0x2F.
[[nodiscard]] constexpr can_frame sdo_download_request(std::uint8_t node, const SdoRequest& r) noexcept {
  const unsigned size = r.size >= 1 && r.size <= 4 ? r.size : 4U;
  can_frame f = sdo_frame(sdo_rx_id(node), static_cast<std::uint8_t>(0x20U | ((4U - size) << 2) | 0x03U), r.index, r.sub);
  put_le(&f.data[4], r.value, size);
  return f;
}
// Upload (read) request: ccs = 2 -> 0x40.
[[nodiscard]] constexpr can_frame sdo_upload_request(std::uint8_t node, std::uint16_t index, std::uint8_t sub) noexcept {
  return sdo_frame(sdo_rx_id(node), 0x40, index, sub);
}
// Server side (the emulator, fake drives): download response scs = 3 -> 0x60.
[[nodiscard]] constexpr can_frame sdo_download_response(std::uint8_t node, std::uint16_t index, std::uint8_t sub) noexcept {
  return sdo_frame(sdo_tx_id(node), 0x60, index, sub);
}
// Expedited upload response: scs = 2, e = 1, s = 1 -> 0x43/0x47/0x4B/0x4F.
[[nodiscard]] constexpr can_frame sdo_upload_response(std::uint8_t node, const SdoRequest& r) noexcept {
  can_frame f = sdo_download_request(node, r);
  f.can_id = sdo_tx_id(node);
  f.data[0] = static_cast<std::uint8_t>(f.data[0] + 0x20U);  // 0x2x -> 0x4x
  return f;
}
// Abort transfer: cs = 4 -> 0x80, abort code LE in bytes 4..7. Either side may send it.
[[nodiscard]] constexpr can_frame sdo_abort(canid_t id, std::uint16_t index, std::uint8_t sub, std::uint32_t code) noexcept {
  can_frame f = sdo_frame(id, 0x80, index, sub);
  put_le(&f.data[4], code, 4);
  return f;
}

enum class SdoKind : std::uint8_t {
  DownloadRequest, UploadRequest, DownloadResponse, UploadResponse, Abort, Unsupported, Malformed
};
struct SdoMessage {
  SdoKind kind = SdoKind::Malformed;
  SdoRequest obj{};
  std::uint32_t abort_code = 0;
};
// Decode a frame on 0x580+id or 0x600+id (which direction is the caller's knowledge).
[[nodiscard]] constexpr SdoMessage decode_sdo(const can_frame& f, bool from_server) noexcept {
  SdoMessage m;
  if (f.len != 8) return m;
  m.obj.index = static_cast<std::uint16_t>(get_le(&f.data[1], 2));
  m.obj.sub = f.data[3];
  const std::uint8_t cs = f.data[0];
  const unsigned ccs = cs >> 5U;
  if (ccs == 4) {
    m.kind = SdoKind::Abort;
    m.abort_code = static_cast<std::uint32_t>(get_le(&f.data[4], 4));
    return m;
  }
  const bool expedited = (cs & 0x02U) != 0;
  const bool sized = (cs & 0x01U) != 0;
  const auto size = static_cast<std::uint8_t>(sized ? 4U - ((cs >> 2U) & 0x03U) : 4U);
  if (!from_server && ccs == 1) {
    if (!expedited) { m.kind = SdoKind::Unsupported; return m; }
    m.kind = SdoKind::DownloadRequest;
    m.obj.size = size;
    m.obj.value = static_cast<std::uint32_t>(get_le(&f.data[4], size));
  } else if (!from_server && ccs == 2) {
    m.kind = SdoKind::UploadRequest;
  } else if (from_server && ccs == 3) {
    m.kind = SdoKind::DownloadResponse;
  } else if (from_server && ccs == 2) {
    if (!expedited) { m.kind = SdoKind::Unsupported; return m; }
    m.kind = SdoKind::UploadResponse;
    m.obj.size = sized ? size : 0;
    m.obj.value = static_cast<std::uint32_t>(get_le(&f.data[4], size));
  } else {
    m.kind = SdoKind::Unsupported;
  }
  return m;
}

// ---- EMCY, CiA 301 §7.2.7: 8 bytes: error code (u16 LE), error register 0x1001, 5 bytes
// manufacturer-specific. Codes from CiA 301 Table 21 and CiA 402 (IEC 61800-7-201) annex.
inline constexpr std::array<CodeEntry, 33> kEmcyCodes{{
    {0x0000, "reset", "Error reset or no error"},
    {0x1000, "generic", "Generic error"},
    {0x2000, "current", "Current"},
    {0x2100, "current_input", "Current, device input side"},
    {0x2200, "current_internal", "Current inside the device"},
    {0x2300, "current_output", "Current, device output side"},
    {0x2310, "overcurrent", "Continuous over current"},
    {0x2320, "short_circuit", "Short circuit / earth leakage"},
    {0x3000, "voltage", "Voltage"},
    {0x3210, "dc_overvoltage", "DC link over-voltage"},
    {0x3220, "dc_undervoltage", "DC link under-voltage"},
    {0x4000, "temperature", "Temperature"},
    {0x4210, "device_temperature", "Excess temperature device"},
    {0x4310, "drive_temperature", "Excess temperature drive"},
    {0x5000, "hardware", "Device hardware"},
    {0x5530, "data_storage", "Device hardware: data storage (EEPROM)"},
    {0x6000, "software", "Device software"},
    {0x7000, "additional_modules", "Additional modules"},
    {0x7305, "encoder", "Incremental sensor 1 fault"},
    {0x8000, "monitoring", "Monitoring"},
    {0x8100, "communication", "Communication"},
    {0x8110, "can_overrun", "CAN overrun (objects lost)"},
    {0x8120, "error_passive", "CAN in error passive mode"},
    {0x8130, "heartbeat", "Life guard error or heartbeat error"},
    {0x8140, "bus_off_recovered", "Recovered from bus off"},
    {0x8150, "id_collision", "CAN-ID collision"},
    {0x8200, "protocol", "Protocol error"},
    {0x8210, "pdo_length", "PDO not processed due to length error"},
    {0x8220, "pdo_length_exceeded", "PDO length exceeded"},
    {0x8611, "following_error", "Following error"},
    {0x9000, "external", "External error"},
    {0xF000, "additional_functions", "Additional functions"},
    {0xFF00, "device_specific", "Device specific"},
}};
// Most specific entry: exact code, else its class xx00, else its group x000.
[[nodiscard]] constexpr const CodeEntry& emcy_entry(std::uint16_t code) noexcept {
  for (const std::uint32_t probe : {std::uint32_t{code}, code & 0xFF00U, code & 0xF000U}) {
    if (const auto* e = find_code(kEmcyCodes, probe)) return *e;
  }
  return kEmcyCodes[1];  // generic
}
struct Emcy {
  std::uint16_t code = 0;
  std::uint8_t error_register = 0;  // 0x1001
  std::array<std::uint8_t, 5> vendor{};
};
[[nodiscard]] constexpr std::optional<Emcy> decode_emcy(const can_frame& f) noexcept {
  if (f.len != 8) return std::nullopt;
  Emcy e;
  e.code = static_cast<std::uint16_t>(get_le(f.data, 2));
  e.error_register = f.data[2];
  for (unsigned i = 0; i < 5; ++i) e.vendor[i] = f.data[3 + i];
  return e;
}
[[nodiscard]] constexpr can_frame emcy_frame(std::uint8_t node, const Emcy& e) noexcept {
  can_frame f{};
  f.can_id = emcy_id(node);
  f.len = 8;
  put_le(f.data, e.code, 2);
  f.data[2] = e.error_register;
  for (unsigned i = 0; i < 5; ++i) f.data[3 + i] = e.vendor[i];
  return f;
}

// ---- PDO mapping, CiA 301 §7.4.7: RPDO comm 0x1400+n, mapping 0x1600+n; TPDO comm 0x1800+n,
// mapping 0x1A00+n. Mapping entry (u32) = index << 16 | sub << 8 | bit length.
inline constexpr std::uint16_t kRpdoCommBase = 0x1400;
inline constexpr std::uint16_t kRpdoMapBase = 0x1600;
inline constexpr std::uint16_t kTpdoCommBase = 0x1800;
inline constexpr std::uint16_t kTpdoMapBase = 0x1A00;
inline constexpr std::uint8_t kCommSubCobId = 1;       // bit 31 = PDO not valid
inline constexpr std::uint8_t kCommSubTransType = 2;   // 1..240: every n-th SYNC
inline constexpr std::uint8_t kCommSubSyncStart = 6;   // TPDO only: first SYNC counter value
inline constexpr std::uint32_t kCobIdInvalid = 0x80000000U;
inline constexpr std::uint16_t kSyncCounterOverflow = 0x1019;  // u8: 0 = no counter, 2..240

struct MappedObject {
  std::uint16_t index = 0;
  std::uint8_t sub = 0;
  std::uint8_t bits = 0;  // 8, 16 or 32
  bool is_signed = false;
  [[nodiscard]] constexpr std::uint32_t entry() const noexcept {
    return (std::uint32_t{index} << 16) | (std::uint32_t{sub} << 8) | bits;
  }
  constexpr bool operator==(const MappedObject&) const = default;
};

inline constexpr std::size_t kMaxMapped = 8;
struct PdoMapping {
  std::array<MappedObject, kMaxMapped> objects{};
  std::uint8_t count = 0;
  constexpr PdoMapping() = default;
  constexpr PdoMapping(std::initializer_list<MappedObject> list) noexcept {
    for (const auto& o : list) {
      if (count < kMaxMapped) objects[count++] = o;
    }
  }
  [[nodiscard]] constexpr unsigned total_bits() const noexcept {
    unsigned b = 0;
    for (unsigned i = 0; i < count; ++i) b += objects[i].bits;
    return b;
  }
  [[nodiscard]] constexpr std::uint8_t dlc() const noexcept { return static_cast<std::uint8_t>((total_bits() + 7) / 8); }
  [[nodiscard]] constexpr bool valid() const noexcept {
    for (unsigned i = 0; i < count; ++i) {
      const auto b = objects[i].bits;
      if (b != 8 && b != 16 && b != 32) return false;  // byte-aligned objects only
    }
    return total_bits() <= 64;
  }
  [[nodiscard]] constexpr int find(std::uint16_t index, std::uint8_t sub = 0) const noexcept {
    for (unsigned i = 0; i < count; ++i) {
      if (objects[i].index == index && objects[i].sub == sub) return static_cast<int>(i);
    }
    return -1;
  }
  [[nodiscard]] std::span<const MappedObject> view() const noexcept { return {objects.data(), count}; }
};

// Pack values (one per mapped object, in mapping order, as raw integers; signed values in
// two's complement) into the PDO's data bytes, little-endian. Returns the dlc.
[[nodiscard]] constexpr std::uint8_t pack_pdo(const PdoMapping& m, std::span<const std::int64_t> values,
                                              std::uint8_t* data8) noexcept {
  unsigned byte = 0;
  for (unsigned i = 0; i < m.count && i < values.size(); ++i) {
    const unsigned n = m.objects[i].bits / 8U;
    put_le(&data8[byte], static_cast<std::uint64_t>(values[i]), n);
    byte += n;
  }
  return static_cast<std::uint8_t>(byte);
}
// Unpack into values (sign-extended for signed objects). false if the frame is shorter than the
// mapping (CiA 301: a PDO with too few bytes is not processed, EMCY 0x8210 on the drive side).
[[nodiscard]] constexpr bool unpack_pdo(const PdoMapping& m, const can_frame& f, std::span<std::int64_t> values) noexcept {
  if (f.len < m.dlc() || values.size() < m.count) return false;
  unsigned byte = 0;
  for (unsigned i = 0; i < m.count; ++i) {
    const unsigned n = m.objects[i].bits / 8U;
    std::uint64_t raw = get_le(&f.data[byte], n);
    if (m.objects[i].is_signed && n < 8 && (raw & (std::uint64_t{1} << (8 * n - 1))) != 0U) {
      raw |= ~std::uint64_t{0} << (8 * n);
    }
    values[i] = static_cast<std::int64_t>(raw);
    byte += n;
  }
  return true;
}

// Transmission type (0x1800+n sub 2, 0x1400+n sub 2), CiA 301 §7.4.8.
inline constexpr std::uint8_t kTransAcyclicSync = 0;
inline constexpr std::uint8_t kTransSyncMax = 240;   // 1..240: after every n-th SYNC
inline constexpr std::uint8_t kTransEventVendor = 254;
inline constexpr std::uint8_t kTransEventProfile = 255;

// Is a synchronous TPDO of transmission type n (1..240) with sync start value s (0x1800 sub 6)
// due at the SYNC carrying `counter` (1..overflow)? CiA 301 §7.4.8: with a SYNC counter the PDO
// is first sent at the SYNC whose counter equals s, then every n-th SYNC. With the overflow
// value a multiple of n (the master validates this) that is (counter - s) mod n == 0.
// s = 0 (no start value): due whenever counter mod n == 0. Used by master AND emulator.
[[nodiscard]] constexpr bool tpdo_due(std::uint8_t trans_type, std::uint8_t sync_start, std::uint8_t counter) noexcept {
  if (trans_type == 0 || trans_type > kTransSyncMax) return false;
  if (trans_type == 1) return true;
  const int s = sync_start == 0 ? 0 : sync_start;
  const int d = (static_cast<int>(counter) - s) % trans_type;
  return d == 0;
}

}  // namespace ff::drivers::canopen
