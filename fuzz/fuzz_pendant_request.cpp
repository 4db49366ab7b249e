// libFuzzer target: the pendant protocol's request parse (daemon/pendant_request.hpp) from
// arbitrary bytes, on both sockets and with and without control rights.
// Contract checked: no throw or crash; a request is either refused with a code and message
// or names a command of the table; the status socket never passes a non-read-only command,
// and control commands never pass without control rights.
#include "daemon/pendant_request.hpp"

#include <cstdint>
#include <cstdlib>
#include <string_view>

namespace proto = ff::daemon::protocol;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size > proto::kMaxLineBytes) return 0;  // longer lines never reach the parse (line_too_long)
  const std::string_view line(reinterpret_cast<const char*>(data), size);
  for (int socket = 0; socket < 2; ++socket) {
    for (int control = 0; control < 2; ++control) {
      const proto::RequestHead h = proto::parse_request(line, socket == 1, control == 1);
      if (h.error) {
        if (h.message.empty()) std::abort();
        if (*h.error == proto::Error::parse_error && !h.id.is_null()) std::abort();
        continue;
      }
      if (h.info == nullptr || proto::find_command(h.info->name) != h.info) std::abort();
      if (!h.req.is_object() || !(h.id.is_number() || h.id.is_string())) std::abort();
      if (socket == 0 && h.access != proto::Access::read_only) std::abort();
      if (control == 0 && h.access == proto::Access::control) std::abort();
    }
  }
  return 0;
}
