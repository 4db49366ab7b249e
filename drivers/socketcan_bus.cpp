// socketcan:IFACE — raw CAN socket (linux/can/raw.h), checked like candump.c and then some:
// non-blocking socket, kernel filters (CAN_RAW_FILTER), all error classes enabled
// (CAN_RAW_ERR_FILTER = CAN_ERR_MASK) and decoded into counters, SO_RXQ_OVFL drop counter read
// from recvmsg's control data, read sizes validated against CAN_MTU, ENETDOWN reported, every
// setsockopt checked. receive() waits with ppoll() until the caller's deadline.
#include <linux/can/error.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "drivers/backends.hpp"

namespace ff::drivers::detail {
namespace {

std::string errno_text(std::string_view iface, const char* what) {
  return "socketcan:" + std::string(iface) + ": " + what + ": " + std::strerror(errno);
}

class SocketCanBus final : public CanBus {
 public:
  SocketCanBus(std::string name, int fd) : name_(std::move(name)), fd_(fd) {}
  ~SocketCanBus() override { (void)close(fd_); }

  SendStatus send(const can_frame& frame) noexcept override {
    if (frame.len > CAN_MAX_DLEN) {
      bump(c_.bad_frames);
      return SendStatus::BadFrame;
    }
    for (;;) {
      const ssize_t n = write(fd_, &frame, CAN_MTU);
      if (n == static_cast<ssize_t>(CAN_MTU)) {
        bump(c_.sent);
        return SendStatus::Ok;
      }
      if (n >= 0) {  // a raw CAN socket writes whole frames or nothing
        bump(c_.errors);
        return SendStatus::Error;
      }
      switch (errno) {
        case EINTR: continue;
        case EAGAIN:
        case ENOBUFS: bump(c_.tx_errors); return SendStatus::WouldBlock;  // TX queue full
        case ENETDOWN: bump(c_.down_events); return SendStatus::Down;
        default: bump(c_.errors); return SendStatus::Error;
      }
    }
  }

  RecvStatus receive(can_frame& out, Clock::time_point deadline) noexcept override {
    for (;;) {
      can_frame f{};
      iovec iov{&f, sizeof f};
      alignas(cmsghdr) char ctrl[CMSG_SPACE(sizeof(std::uint32_t))];
      msghdr msg{};
      msg.msg_iov = &iov;
      msg.msg_iovlen = 1;
      msg.msg_control = ctrl;
      msg.msg_controllen = sizeof ctrl;
      const ssize_t n = recvmsg(fd_, &msg, MSG_DONTWAIT);
      if (n < 0) {
        if (errno == EINTR) continue;
        if (errno == ENETDOWN) {
          bump(c_.down_events);
          return RecvStatus::Down;
        }
        if (errno != EAGAIN) {
          bump(c_.errors);
          return RecvStatus::Error;
        }
        const auto now = Clock::now();
        if (now >= deadline) return RecvStatus::Timeout;
        const auto left = std::chrono::duration_cast<std::chrono::nanoseconds>(deadline - now).count();
        timespec ts{static_cast<time_t>(left / 1'000'000'000), static_cast<long>(left % 1'000'000'000)};
        pollfd p{fd_, POLLIN, 0};
        const int rc = ppoll(&p, 1, &ts, nullptr);
        if (rc < 0 && errno != EINTR) {
          bump(c_.errors);
          return RecvStatus::Error;
        }
        if (rc > 0 && (p.revents & (POLLERR | POLLNVAL)) != 0) {
          // POLLERR: pending socket error (e.g. ENETDOWN); recvmsg reports it next round.
          if ((p.revents & POLLNVAL) != 0) {
            bump(c_.errors);
            return RecvStatus::Error;
          }
        }
        continue;
      }
      // SO_RXQ_OVFL: the kernel attaches its cumulative drop count for this socket.
      for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c != nullptr; c = CMSG_NXTHDR(&msg, c)) {
        if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SO_RXQ_OVFL) {
          std::uint32_t drops = 0;
          std::memcpy(&drops, CMSG_DATA(c), sizeof drops);
          c_.dropped.store(drops, std::memory_order_relaxed);
        }
      }
      if (n != static_cast<ssize_t>(CAN_MTU) || (msg.msg_flags & MSG_TRUNC) != 0 || f.len > CAN_MAX_DLEN) {
        bump(c_.bad_frames);  // CAN FD or truncated: not ours (CAN_RAW_FD_FRAMES stays off)
        continue;
      }
      if ((f.can_id & CAN_ERR_FLAG) != 0U) {
        count_error_frame(c_, f);  // error frames go to counters, never to the caller
        continue;
      }
      out = f;
      bump(c_.received);
      return RecvStatus::Ok;
    }
  }

  bool set_filters(std::span<const can_filter> filters, std::string& error) override {
    if (filters.size() > kMaxFilters) {
      error = name_ + ": " + std::to_string(filters.size()) + " filters > max " + std::to_string(kMaxFilters);
      return false;
    }
    // An empty list (nullptr, 0) makes the socket receive no data frames (linux/can/raw.h).
    if (setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_FILTER, filters.empty() ? nullptr : filters.data(),
                   static_cast<socklen_t>(filters.size() * sizeof(can_filter))) != 0) {
      error = errno_text(name_, "setsockopt(CAN_RAW_FILTER)");
      return false;
    }
    return true;
  }
  BusCounters counters() const noexcept override { return c_.snapshot(); }
  std::string_view name() const noexcept override { return name_; }

 private:
  std::string name_;
  int fd_;
  AtomicBusCounters c_;
};

}  // namespace

std::unique_ptr<CanBus> open_socketcan(std::string_view iface, const BusOptions& o, std::string& error) {
  if (iface.empty() || iface.size() >= IFNAMSIZ) {
    error = "socketcan:" + std::string(iface) + ": interface name must be 1.." + std::to_string(IFNAMSIZ - 1) + " characters";
    return nullptr;
  }
  const int fd = socket(PF_CAN, SOCK_RAW | SOCK_NONBLOCK | SOCK_CLOEXEC, CAN_RAW);
  if (fd < 0) {
    error = errno == EAFNOSUPPORT
                ? "socketcan:" + std::string(iface) + ": socket(AF_CAN): kernel has no CAN (EAFNOSUPPORT)"
                : errno_text(iface, "socket(AF_CAN)");
    return nullptr;
  }
  auto fail = [&](const char* what) {
    error = errno_text(iface, what);
    (void)close(fd);
    return nullptr;
  };
  const std::string name(iface);
  const unsigned ifindex = if_nametoindex(name.c_str());
  if (ifindex == 0) return fail("if_nametoindex");
  const can_err_mask_t err_mask = CAN_ERR_MASK;  // every error class (linux/can/error.h)
  if (setsockopt(fd, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &err_mask, sizeof err_mask) != 0) {
    return fail("setsockopt(CAN_RAW_ERR_FILTER)");
  }
  const int loopback = 1;  // other sockets on this host see our frames (vcan semantics)
  if (setsockopt(fd, SOL_CAN_RAW, CAN_RAW_LOOPBACK, &loopback, sizeof loopback) != 0) {
    return fail("setsockopt(CAN_RAW_LOOPBACK)");
  }
  const int own = o.receive_own ? 1 : 0;
  if (setsockopt(fd, SOL_CAN_RAW, CAN_RAW_RECV_OWN_MSGS, &own, sizeof own) != 0) {
    return fail("setsockopt(CAN_RAW_RECV_OWN_MSGS)");
  }
  const int on = 1;
  if (setsockopt(fd, SOL_SOCKET, SO_RXQ_OVFL, &on, sizeof on) != 0) return fail("setsockopt(SO_RXQ_OVFL)");
  if (o.socketcan_rcvbuf_bytes > 0 &&
      setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &o.socketcan_rcvbuf_bytes, sizeof o.socketcan_rcvbuf_bytes) != 0) {
    return fail("setsockopt(SO_RCVBUF)");
  }
  sockaddr_can addr{};
  addr.can_family = AF_CAN;
  addr.can_ifindex = static_cast<int>(ifindex);
  if (bind(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) return fail("bind");
  return std::make_unique<SocketCanBus>(name, fd);
}

}  // namespace ff::drivers::detail
