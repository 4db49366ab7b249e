// The pure first step of serving one request line (daemon/pendant_protocol.hpp "Requests"):
// parse the JSON object, take its id and cmd, look the command up and apply the access rule
// of the socket and peer. No I/O, no state: the server (daemon/pendant_server.cpp) calls it
// for every line, and fuzz/fuzz_pendant_request.cpp feeds it arbitrary bytes. Not RT.
#pragma once

#include "daemon/pendant_protocol.hpp"

#include <nlohmann/json.hpp>

#include <optional>
#include <string>
#include <string_view>

namespace ff::daemon::protocol {

struct RequestHead {
  nlohmann::json req;                 // the request object (set once the line parsed)
  nlohmann::json id;                  // null until a usable id was found (the reply's "id")
  const CommandInfo* info = nullptr;  // set when the command exists
  Access access = Access::read_only;  // the access this request needs
  std::optional<Error> error;         // set: answer with this code and message, do not dispatch
  std::string message;
};

// on_pendant: the line came on the pendant socket (else the status socket); may_control: the
// peer passed the control check (uid 0, the daemon's uid or the control group).
inline RequestHead parse_request(std::string_view line, bool on_pendant, bool may_control) {
  RequestHead h;
  const auto fail = [&](Error e, std::string m) {
    h.error = e;
    h.message = std::move(m);
    return h;
  };
  h.req = nlohmann::json::parse(line.begin(), line.end(), nullptr, false);
  if (h.req.is_discarded() || !h.req.is_object()) {
    h.req = nullptr;
    return fail(Error::parse_error, "the line is not a JSON object");
  }
  const auto id = h.req.find("id");
  if (id == h.req.end() || !(id->is_number() || id->is_string()))
    return fail(Error::bad_argument, "every request needs an id (number or string)");
  h.id = *id;
  const auto cmd = h.req.find("cmd");
  if (cmd == h.req.end() || !cmd->is_string())
    return fail(Error::bad_argument, "every request needs a cmd (string)");
  const std::string& name = cmd->get_ref<const std::string&>();
  h.info = find_command(name);
  if (h.info == nullptr)
    return fail(Error::unknown_command, "no command '" + name + "' (see ffctl --help)");
  h.access = h.info->access;
  const auto action = h.req.find("action");
  if (name == "waypoint" && action != h.req.end() && *action == "list") h.access = Access::read_only;
  if (h.access != Access::read_only && !on_pendant)
    return fail(Error::permission_denied, "the status socket serves read-only commands only");
  if (h.access == Access::control && !may_control)
    return fail(Error::permission_denied, "needs uid 0 or membership in the control group");
  return h;
}

}  // namespace ff::daemon::protocol
