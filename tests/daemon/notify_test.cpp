// Tests of daemon/notify.cpp against a fake systemd: an AF_UNIX datagram socket bound in a
// temporary directory (or in the abstract namespace), named by $NOTIFY_SOCKET, from which
// the test reads what the daemon would have told systemd.
#include "daemon/notify.hpp"

#include <gtest/gtest.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <cstring>
#include <optional>
#include <string>

namespace {

using namespace std::chrono_literals;
using ff::daemon::notify_ready;
using ff::daemon::notify_status;
using ff::daemon::notify_stopping;
using ff::daemon::notify_watchdog;
using ff::daemon::watchdog_enabled;

// A fake $NOTIFY_SOCKET. path starting with '@': abstract namespace (as systemd spells it).
class FakeSystemd {
 public:
  explicit FakeSystemd(bool abstract) {
    fd_ = socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    EXPECT_GE(fd_, 0) << std::strerror(errno);
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    socklen_t len = 0;
    if (abstract) {
      name_ = "@forcefree-notify-test-" + std::to_string(getpid());
      std::memcpy(addr.sun_path + 1, name_.data() + 1, name_.size() - 1);  // sun_path[0] = 0
      len = static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + name_.size());
    } else {
      char tmpl[] = "/tmp/forcefree-notify-test-XXXXXX";
      const char* dir = mkdtemp(tmpl);
      EXPECT_NE(dir, nullptr) << std::strerror(errno);
      dir_ = dir;
      name_ = dir_ + "/notify";
      std::memcpy(addr.sun_path, name_.c_str(), name_.size() + 1);
      len = static_cast<socklen_t>(sizeof addr);
    }
    EXPECT_EQ(bind(fd_, reinterpret_cast<const sockaddr*>(&addr), len), 0) << std::strerror(errno);
    setenv("NOTIFY_SOCKET", name_.c_str(), 1);
  }
  ~FakeSystemd() {
    unsetenv("NOTIFY_SOCKET");
    close(fd_);
    if (!dir_.empty()) {
      unlink(name_.c_str());
      rmdir(dir_.c_str());
    }
  }
  FakeSystemd(const FakeSystemd&) = delete;
  FakeSystemd& operator=(const FakeSystemd&) = delete;

  // The next datagram, or nullopt if none arrives within the timeout.
  std::optional<std::string> receive(std::chrono::milliseconds timeout = 2000ms) const {
    pollfd p{fd_, POLLIN, 0};
    if (poll(&p, 1, static_cast<int>(timeout.count())) != 1) return std::nullopt;
    char buf[4096];
    const ssize_t n = recv(fd_, buf, sizeof buf, 0);
    if (n < 0) return std::nullopt;
    return std::string(buf, static_cast<std::size_t>(n));
  }

 private:
  int fd_ = -1;
  std::string dir_, name_;
};

TEST(Notify, sends_ready_status_watchdog_and_stopping_to_a_path_socket) {
  const FakeSystemd systemd(false);
  notify_ready();
  EXPECT_EQ(systemd.receive(), "READY=1");
  notify_status("cycle 1000 Hz, mode disabled");
  EXPECT_EQ(systemd.receive(), "STATUS=cycle 1000 Hz, mode disabled");
  notify_watchdog();
  EXPECT_EQ(systemd.receive(), "WATCHDOG=1");
  notify_stopping();
  EXPECT_EQ(systemd.receive(), "STOPPING=1");
}

TEST(Notify, sends_to_an_abstract_socket_named_with_at_sign) {
  const FakeSystemd systemd(true);
  notify_watchdog();
  EXPECT_EQ(systemd.receive(), "WATCHDOG=1");
}

TEST(Notify, keeps_notify_socket_so_later_messages_still_arrive) {
  const FakeSystemd systemd(false);
  for (int i = 0; i < 3; ++i) {
    notify_watchdog();
    EXPECT_EQ(systemd.receive(), "WATCHDOG=1") << "message " << i;
  }
  EXPECT_NE(std::getenv("NOTIFY_SOCKET"), nullptr);
}

TEST(Notify, status_newlines_become_spaces_so_they_cannot_inject_assignments) {
  const FakeSystemd systemd(false);
  notify_status("fault\nREADY=1");
  EXPECT_EQ(systemd.receive(), "STATUS=fault READY=1");
  EXPECT_EQ(systemd.receive(100ms), std::nullopt);
}

TEST(Notify, is_a_no_op_without_notify_socket) {
  unsetenv("NOTIFY_SOCKET");
  notify_ready();  // must neither crash nor block
  notify_status("x");
  notify_watchdog();
  notify_stopping();
  SUCCEED();
}

class Watchdog : public ::testing::Test {
 protected:
  void TearDown() override {
    unsetenv("WATCHDOG_USEC");
    unsetenv("WATCHDOG_PID");
  }
};

TEST_F(Watchdog, reports_the_interval_systemd_set_for_this_process) {
  setenv("WATCHDOG_USEC", "1000000", 1);
  setenv("WATCHDOG_PID", std::to_string(getpid()).c_str(), 1);
  std::chrono::microseconds interval{0};
  EXPECT_TRUE(watchdog_enabled(&interval));
  EXPECT_EQ(interval, 1s);
  EXPECT_TRUE(watchdog_enabled(nullptr));
}

TEST_F(Watchdog, is_enabled_when_watchdog_pid_is_unset) {
  setenv("WATCHDOG_USEC", "500000", 1);
  std::chrono::microseconds interval{0};
  EXPECT_TRUE(watchdog_enabled(&interval));
  EXPECT_EQ(interval, 500ms);
}

TEST_F(Watchdog, is_disabled_for_another_process_and_leaves_interval_alone) {
  setenv("WATCHDOG_USEC", "1000000", 1);
  setenv("WATCHDOG_PID", std::to_string(getpid() + 1).c_str(), 1);
  std::chrono::microseconds interval{7};
  EXPECT_FALSE(watchdog_enabled(&interval));
  EXPECT_EQ(interval, std::chrono::microseconds{7});
}

TEST_F(Watchdog, is_disabled_without_watchdog_usec_or_when_it_is_malformed) {
  EXPECT_FALSE(watchdog_enabled(nullptr));
  setenv("WATCHDOG_USEC", "soon", 1);
  EXPECT_FALSE(watchdog_enabled(nullptr));
}

}  // namespace
