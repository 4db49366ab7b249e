// One behavioural suite for both bus backends (typed gtest): the sim bus must behave like vcan.
// The socketcan instantiation needs vcan0 (tests/vm provides it); it skips where the kernel has
// no CAN.
#include <gtest/gtest.h>
#include <fcntl.h>
#include <sys/mman.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <thread>

#include <linux/can/error.h>

#include <csignal>
#include <cstdlib>

#include "drivers/can_bus.hpp"

using namespace ff::drivers;
using namespace std::chrono_literals;

namespace {

std::string unique_sim_name() {
  static std::atomic<int> n{0};
  return "test-" + std::to_string(getpid()) + "-" + std::to_string(n.fetch_add(1));
}

struct SimBackend {
  static constexpr bool kSim = true;
  std::string name = "sim:" + unique_sim_name();
  std::unique_ptr<CanBus> open(BusOptions o, std::string& err) { return open_bus(name, o, err); }
  void cleanup() {
    std::string err;
    (void)unlink_sim_bus(name, err);
  }
};
struct SocketcanBackend {
  static constexpr bool kSim = false;
  std::string name = "socketcan:vcan0";
  std::unique_ptr<CanBus> open(BusOptions o, std::string& err) { return open_bus(name, o, err); }
  void cleanup() {}
};

can_frame frame(canid_t id, std::uint8_t b0 = 0, std::uint8_t len = 1) {
  can_frame f{};
  f.can_id = id;
  f.len = len;
  f.data[0] = b0;
  return f;
}

template <class B>
class BusSuite : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string err;
    probe_ = backend_.open({}, err);
    if (!probe_) {
      if (err.find("EAFNOSUPPORT") != std::string::npos) {
        GTEST_SKIP() << "kernel has no CAN (EAFNOSUPPORT); the socketcan suite runs in tests/vm";
      }
      if (!B::kSim) GTEST_SKIP() << "cannot open vcan0 (" << err << "); the socketcan suite runs in tests/vm";
      FAIL() << err;
    }
    // Drain anything left on a shared vcan0 from earlier tests.
    can_frame f{};
    while (probe_->receive(f, Clock::now()) == RecvStatus::Ok) {}
  }
  void TearDown() override {
    probe_.reset();
    backend_.cleanup();
  }
  std::unique_ptr<CanBus> node(BusOptions o = {}) {
    std::string err;
    auto b = backend_.open(o, err);
    EXPECT_TRUE(b) << err;
    return b;
  }
  B backend_;
  std::unique_ptr<CanBus> probe_;
};

using Backends = ::testing::Types<SimBackend, SocketcanBackend>;
class BackendNames {
 public:
  template <class T>
  static std::string GetName(int) { return T::kSim ? "sim" : "socketcan"; }
};
TYPED_TEST_SUITE(BusSuite, Backends, BackendNames);

TYPED_TEST(BusSuite, delivers_every_frame_to_other_nodes_in_order) {
  auto a = this->node();
  auto b = this->node();
  auto c = this->node();
  for (int i = 0; i < 200; ++i) ASSERT_EQ(a->send(frame(0x100 + (i % 16), static_cast<std::uint8_t>(i))), SendStatus::Ok);
  for (auto* rx : {b.get(), c.get()}) {
    for (int i = 0; i < 200; ++i) {
      can_frame f{};
      ASSERT_EQ(rx->receive(f, Clock::now() + 1s), RecvStatus::Ok) << i;
      EXPECT_EQ(f.can_id, static_cast<canid_t>(0x100 + (i % 16)));
      EXPECT_EQ(f.data[0], static_cast<std::uint8_t>(i));
    }
  }
  EXPECT_EQ(a->counters().sent, 200U);
  EXPECT_EQ(b->counters().received, 200U);
  EXPECT_EQ(b->counters().dropped, 0U);
}

TYPED_TEST(BusSuite, sender_does_not_see_its_own_frames_by_default) {
  auto a = this->node();
  auto b = this->node();
  ASSERT_EQ(a->send(frame(0x123)), SendStatus::Ok);
  can_frame f{};
  EXPECT_EQ(a->receive(f, Clock::now() + 20ms), RecvStatus::Timeout);
  EXPECT_EQ(b->receive(f, Clock::now() + 1s), RecvStatus::Ok);
}

TYPED_TEST(BusSuite, receive_own_flag_echoes_own_frames) {
  BusOptions o;
  o.receive_own = true;
  auto a = this->node(o);
  ASSERT_EQ(a->send(frame(0x321, 7)), SendStatus::Ok);
  can_frame f{};
  ASSERT_EQ(a->receive(f, Clock::now() + 1s), RecvStatus::Ok);
  EXPECT_EQ(f.can_id, 0x321U);
  EXPECT_EQ(f.data[0], 7);
}

TYPED_TEST(BusSuite, filters_select_by_id_and_mask) {
  auto a = this->node();
  auto b = this->node();
  std::string err;
  // Accept TPDO1 of any node (0x180..0x1FF) and exactly 0x080 (SYNC).
  const can_filter fl[] = {{0x180, 0x780 | CAN_EFF_FLAG | CAN_RTR_FLAG}, {0x080, CAN_SFF_MASK | CAN_EFF_FLAG}};
  ASSERT_TRUE(b->set_filters(fl, err)) << err;
  for (canid_t id : {0x181U, 0x200U, 0x080U, 0x1FFU, 0x081U, 0x701U}) ASSERT_EQ(a->send(frame(id)), SendStatus::Ok);
  std::vector<canid_t> got;
  can_frame f{};
  while (b->receive(f, Clock::now() + 50ms) == RecvStatus::Ok) got.push_back(f.can_id);
  EXPECT_EQ(got, (std::vector<canid_t>{0x181, 0x080, 0x1FF}));

  // Inverted filter: everything except heartbeats.
  const can_filter inv[] = {{0x700 | CAN_INV_FILTER, 0x780}};
  ASSERT_TRUE(b->set_filters(inv, err)) << err;
  for (canid_t id : {0x701U, 0x181U}) ASSERT_EQ(a->send(frame(id)), SendStatus::Ok);
  ASSERT_EQ(b->receive(f, Clock::now() + 1s), RecvStatus::Ok);
  EXPECT_EQ(f.can_id, 0x181U);

  // Empty list: nothing.
  ASSERT_TRUE(b->set_filters({}, err)) << err;
  ASSERT_EQ(a->send(frame(0x181)), SendStatus::Ok);
  EXPECT_EQ(b->receive(f, Clock::now() + 20ms), RecvStatus::Timeout);
}

TYPED_TEST(BusSuite, receive_times_out_at_the_deadline_without_burning_a_core) {
  auto b = this->node();
  can_frame f{};
  EXPECT_EQ(b->receive(f, Clock::now() - 1ms), RecvStatus::Timeout);  // past deadline = poll
  rusage r0{}, r1{};
  ASSERT_EQ(getrusage(RUSAGE_THREAD, &r0), 0);
  const auto t0 = Clock::now();
  EXPECT_EQ(b->receive(f, t0 + 50ms), RecvStatus::Timeout);
  const auto waited = Clock::now() - t0;
  ASSERT_EQ(getrusage(RUSAGE_THREAD, &r1), 0);
  EXPECT_GE(waited, 50ms);  // never before the deadline
  // After it: a hang detector only (a loaded machine or a QEMU guest wakes the thread late;
  // how late is the host's, not the bus's). Not burning a core is the CPU time below.
  EXPECT_LT(waited, 5s);
  const auto cpu_us = (r1.ru_utime.tv_sec - r0.ru_utime.tv_sec + r1.ru_stime.tv_sec - r0.ru_stime.tv_sec) * 1000000L +
                      (r1.ru_utime.tv_usec - r0.ru_utime.tv_usec + r1.ru_stime.tv_usec - r0.ru_stime.tv_usec);
  EXPECT_LT(cpu_us, 10'000) << "a 50 ms wait used " << cpu_us << " us of CPU";
}

TYPED_TEST(BusSuite, blocked_receiver_wakes_when_a_frame_arrives) {
  auto a = this->node();
  auto b = this->node();
  std::thread t([&] {
    std::this_thread::sleep_for(20ms);
    (void)a->send(frame(0x42));
  });
  can_frame f{};
  const auto t0 = Clock::now();
  // Ok, not Timeout: the frame woke it before the deadline (how soon is the host's).
  EXPECT_EQ(b->receive(f, t0 + 10s), RecvStatus::Ok);
  t.join();
}

TYPED_TEST(BusSuite, slow_reader_loses_frames_and_counts_them_without_blocking_writers) {
  BusOptions o;
  o.sim_ring_frames = 64;
  o.socketcan_rcvbuf_bytes = 1;  // kernel rounds up to its minimum (a few dozen frames)
  auto slow = this->node(o);
  auto a = this->node(o);
  constexpr int kSent = 5000;
  int ok = 0;
  for (int i = 0; i < kSent; ++i) ok += a->send(frame(0x100, static_cast<std::uint8_t>(i))) == SendStatus::Ok ? 1 : 0;
  ASSERT_GT(ok, kSent / 2);
  int got = 0;
  can_frame f{};
  while (slow->receive(f, Clock::now() + 20ms) == RecvStatus::Ok) ++got;
  EXPECT_LT(got, ok);
  if constexpr (TypeParam::kSim) {
    const auto c = slow->counters();
    EXPECT_EQ(static_cast<std::uint64_t>(got) + c.dropped, static_cast<std::uint64_t>(ok));
    EXPECT_EQ(f.data[0], static_cast<std::uint8_t>(kSent - 1));  // the newest survive, in order
  }
  // SocketCAN reports its drop count (SO_RXQ_OVFL) on the next frame queued after the drops.
  ASSERT_EQ(a->send(frame(0x101)), SendStatus::Ok);
  ASSERT_EQ(slow->receive(f, Clock::now() + 1s), RecvStatus::Ok);
  EXPECT_EQ(f.can_id, 0x101U);
  EXPECT_GT(slow->counters().dropped, 0U);
  const auto accounted = slow->counters().dropped + static_cast<std::uint64_t>(got);
  if constexpr (TypeParam::kSim) {
    EXPECT_EQ(accounted, static_cast<std::uint64_t>(ok));
  } else {
    // vcan loops frames back through the netif_rx backlog (netdev_max_backlog); a burst can
    // also be dropped there, before any socket: invisible to SO_RXQ_OVFL (softnet_stat).
    EXPECT_LE(accounted, static_cast<std::uint64_t>(ok));
    EXPECT_GE(accounted, static_cast<std::uint64_t>(ok) * 9 / 10);
  }
}

TYPED_TEST(BusSuite, concurrent_writers_each_arrive_in_their_order) {
  auto rx = this->node();
  constexpr int kPer = 500;
  auto writer = [&](canid_t id) {
    auto w = this->node();
    for (int i = 0; i < kPer; ++i) {
      can_frame f = frame(id, static_cast<std::uint8_t>(i & 0xFF), 2);
      f.data[1] = static_cast<std::uint8_t>(i >> 8);
      while (w->send(f) == SendStatus::WouldBlock) std::this_thread::yield();
      if ((i & 63) == 0) std::this_thread::sleep_for(1ms);  // stay below vcan/socket buffers
    }
  };
  std::thread t1(writer, 0x10), t2(writer, 0x20);
  int last[2] = {-1, -1};
  int received = 0;
  bool in_order = true;
  can_frame f{};
  while (received < 2 * kPer && rx->receive(f, Clock::now() + 1s) == RecvStatus::Ok) {
    const int k = f.can_id == 0x10 ? 0 : 1;
    const int v = f.data[0] | (f.data[1] << 8);
    if (v <= last[k]) in_order = false;
    last[k] = v;
    ++received;
  }
  t1.join();
  t2.join();
  EXPECT_TRUE(in_order);
  EXPECT_EQ(last[0], kPer - 1);
  if (TypeParam::kSim) {
    EXPECT_EQ(received, 2 * kPer);  // the sim ring (4096) holds both bursts
  } else if (received < 2 * kPer) {
    // A descheduled reader (TCG guest) may overflow its socket buffer: then every missing
    // frame must be in the drop count, which arrives with the next queued frame.
    auto probe = this->node();
    ASSERT_EQ(probe->send(frame(0x30)), SendStatus::Ok);
    ASSERT_EQ(rx->receive(f, Clock::now() + 1s), RecvStatus::Ok);
    EXPECT_EQ(static_cast<std::uint64_t>(received) + rx->counters().dropped, 2U * kPer);
  }
}

TYPED_TEST(BusSuite, frames_cross_process_boundaries) {
  auto rx = this->node();
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    std::string err;
    auto tx = this->backend_.open({}, err);
    int rc = tx ? 0 : 10;
    for (int i = 0; tx && i < 100; ++i) rc |= tx->send(frame(0x555, static_cast<std::uint8_t>(i))) == SendStatus::Ok ? 0 : 1;
    _exit(rc);
  }
  int received = 0;
  can_frame f{};
  while (received < 100 && rx->receive(f, Clock::now() + 2s) == RecvStatus::Ok) {
    EXPECT_EQ(f.data[0], static_cast<std::uint8_t>(received));
    ++received;
  }
  int status = 0;
  ASSERT_EQ(waitpid(pid, &status, 0), pid);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
  EXPECT_EQ(received, 100);
}

TYPED_TEST(BusSuite, oversized_frames_are_refused) {
  auto a = this->node();
  can_frame f = frame(0x1);
  f.len = 9;
  EXPECT_EQ(a->send(f), SendStatus::BadFrame);
  EXPECT_EQ(a->counters().bad_frames, 1U);
}

// ---- sim-only behaviour --------------------------------------------------------------------

TEST(SimBus, bit_rate_model_delays_deliveries_of_a_loaded_bus) {
  SimBackend be;
  BusOptions o;
  o.bitrate_bps = 125'000;  // 8-byte frame = 135 bits = 1.08 ms
  std::string err;
  auto a = be.open(o, err);
  ASSERT_TRUE(a) << err;
  auto b = be.open(o, err);
  ASSERT_TRUE(b) << err;
  const auto t0 = Clock::now();
  for (int i = 0; i < 20; ++i) ASSERT_EQ(a->send(frame(0x181, 0, 8)), SendStatus::Ok);
  can_frame f{};
  for (int i = 0; i < 20; ++i) ASSERT_EQ(b->receive(f, t0 + 1s), RecvStatus::Ok);
  const auto took = Clock::now() - t0;
  EXPECT_GE(took, 21ms);  // 20 x 1.08 ms
  EXPECT_LT(took, 5s);  // a hang detector: how late the reader wakes is the host's
  // A deadline before the next arrival times out without consuming it.
  ASSERT_EQ(a->send(frame(0x181, 0, 8)), SendStatus::Ok);
  EXPECT_EQ(b->receive(f, Clock::now() + 100us), RecvStatus::Timeout);
  EXPECT_EQ(b->receive(f, Clock::now() + 10ms), RecvStatus::Ok);
  auto c = be.open({}, err);  // 0 = accept the bus's rate
  EXPECT_TRUE(c) << err;
  o.bitrate_bps = 500'000;
  EXPECT_FALSE(be.open(o, err));
  EXPECT_NE(err.find("125000"), std::string::npos) << err;
  be.cleanup();
}

TEST(SimBus, stale_segment_of_departed_nodes_works_again) {
  SimBackend be;
  std::string err;
  {
    auto a = be.open({}, err);
    auto b = be.open({}, err);
    for (int i = 0; i < 10; ++i) ASSERT_EQ(a->send(frame(0x99)), SendStatus::Ok);
  }  // everyone gone, segment stays
  auto a = be.open({}, err);
  ASSERT_TRUE(a) << err;
  auto b = be.open({}, err);
  ASSERT_TRUE(b) << err;
  can_frame f{};
  EXPECT_EQ(b->receive(f, Clock::now() + 10ms), RecvStatus::Timeout);  // old frames not replayed
  ASSERT_EQ(a->send(frame(0x77)), SendStatus::Ok);
  ASSERT_EQ(b->receive(f, Clock::now() + 1s), RecvStatus::Ok);
  EXPECT_EQ(f.can_id, 0x77U);
  be.cleanup();
}

// Review hole 12 ("a killed ffsim cannot be restarted on the same sim: name"): the segment is
// not what breaks. A node SIGKILLed while it sleeps in receive() (its futex waiter count
// stays) and that created the segment leaves a bus on which a new process on the same name
// and a node that stayed exchange every frame both ways. (What did break was the restarted
// drives' configuration: forcefreed re-configures them, tests/hil "a_killed_ffsim...".)
TEST(SimBus, a_killed_node_leaves_a_bus_that_a_new_process_on_the_same_name_joins) {
  SimBackend be;
  std::string err;
  int ready[2];
  ASSERT_EQ(pipe(ready), 0);
  const pid_t dead = fork();
  ASSERT_GE(dead, 0);
  if (dead == 0) {
    auto n = be.open({}, err);  // the creator of the segment
    const char c = n ? 'y' : 'n';
    (void)!write(ready[1], &c, 1);
    can_frame f{};
    while (n) (void)n->receive(f, Clock::now() + 10s);  // asleep in FUTEX_WAIT when killed
    _exit(1);
  }
  char c = 0;
  ASSERT_EQ(read(ready[0], &c, 1), 1);
  ASSERT_EQ(c, 'y');
  auto stays = be.open({}, err);
  ASSERT_TRUE(stays) << err;
  std::this_thread::sleep_for(50ms);
  ASSERT_EQ(kill(dead, SIGKILL), 0);
  int status = 0;
  ASSERT_EQ(waitpid(dead, &status, 0), dead);
  const pid_t fresh = fork();
  ASSERT_GE(fresh, 0);
  if (fresh == 0) {  // echoes 100 frames back, +1 on the id
    auto n = be.open({}, err);
    if (!n) _exit(10);
    const char ok = 'y';
    (void)!write(ready[1], &ok, 1);
    can_frame f{};
    int echoed = 0;
    while (echoed < 100 && n->receive(f, Clock::now() + 5s) == RecvStatus::Ok) {
      f.can_id += 1;
      if (n->send(f) == SendStatus::Ok) ++echoed;
    }
    _exit(echoed == 100 ? 0 : 11);
  }
  ASSERT_EQ(read(ready[0], &c, 1), 1);
  int back = 0;
  for (int i = 0; i < 100; ++i) {
    ASSERT_EQ(stays->send(frame(0x100, static_cast<std::uint8_t>(i))), SendStatus::Ok);
    can_frame f{};
    if (stays->receive(f, Clock::now() + 5s) == RecvStatus::Ok && f.can_id == 0x101U && f.data[0] == static_cast<std::uint8_t>(i)) ++back;
  }
  ASSERT_EQ(waitpid(fresh, &status, 0), fresh);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << status;
  EXPECT_EQ(back, 100);
  close(ready[0]);
  close(ready[1]);
  be.cleanup();
}

TEST(SimBus, rejects_bad_names_and_a_name_list_in_open_bus) {
  std::string err;
  EXPECT_FALSE(open_bus("sim:has/slash", {}, err));
  EXPECT_FALSE(open_bus("sim:a,b", {}, err));
  EXPECT_NE(err.find("open_buses"), std::string::npos);
  EXPECT_FALSE(open_bus("tcp:x", {}, err));
  const std::string x = unique_sim_name(), y = unique_sim_name();
  std::string list = "sim:";
  list.append(x).append(",").append(y);
  auto v = open_buses(list, {}, err);
  ASSERT_EQ(v.size(), 2U) << err;
  EXPECT_NE(v[0]->name(), v[1]->name());
  (void)unlink_sim_bus(x, err);
  (void)unlink_sim_bus(y, err);
}

TEST(SocketCan, reports_missing_kernel_support_clearly) {
  std::string err;
  auto b = open_bus("socketcan:vcan0", {}, err);
  if (b) GTEST_SKIP() << "this kernel has CAN; nothing to check";
  EXPECT_NE(err.find("vcan0"), std::string::npos) << err;
}

}  // namespace

// ---- socketcan-only behaviour (runs in tests/vm) ----------------------------------------------

TEST(SocketCan, interface_going_down_is_reported_as_down) {
  std::string err;
  auto b = open_bus("socketcan:vcan1", {}, err);
  if (!b) GTEST_SKIP() << "no vcan1 (" << err << "); the socketcan suite runs in tests/vm";
  if (geteuid() != 0) GTEST_SKIP() << "needs root to set vcan1 down";
  ASSERT_EQ(std::system("ip link set vcan1 down"), 0);
  can_frame f = frame(0x1);
  // The kernel reports the socket error (sk_err = ENETDOWN, raw_notify) once, to the first
  // call that looks: receive here. A send to a down interface fails with ENETDOWN regardless.
  EXPECT_EQ(b->receive(f, Clock::now() + 50ms), RecvStatus::Down);
  EXPECT_EQ(b->send(f), SendStatus::Down);
  ASSERT_EQ(std::system("ip link set vcan1 up"), 0);
  EXPECT_EQ(b->send(f), SendStatus::Ok);
  EXPECT_GE(b->counters().down_events, 2U);
}

TEST(SocketCan, error_frames_are_decoded_into_counters) {
  // The decoder is backend-independent; vcan never produces error frames, so feed it directly.
  detail::AtomicBusCounters c;
  can_frame e{};
  e.can_id = CAN_ERR_FLAG | CAN_ERR_CRTL | CAN_ERR_BUSOFF | CAN_ERR_ACK;
  e.len = CAN_ERR_DLC;
  e.data[1] = CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_WARNING | CAN_ERR_CRTL_RX_OVERFLOW;
  detail::count_error_frame(c, e);
  e.can_id = CAN_ERR_FLAG | CAN_ERR_PROT | CAN_ERR_RESTARTED | CAN_ERR_LOSTARB | CAN_ERR_TX_TIMEOUT | CAN_ERR_TRX | CAN_ERR_BUSERROR;
  e.data[1] = 0;
  detail::count_error_frame(c, e);
  const auto s = c.snapshot();
  EXPECT_EQ(s.errors, 2U);
  EXPECT_EQ(s.err_controller, 1U);
  EXPECT_EQ(s.err_passive, 1U);
  EXPECT_EQ(s.err_warning, 1U);
  EXPECT_EQ(s.err_rx_overflow, 1U);
  EXPECT_EQ(s.err_bus_off, 1U);
  EXPECT_EQ(s.err_no_ack, 1U);
  EXPECT_EQ(s.err_protocol, 1U);
  EXPECT_EQ(s.err_restarted, 1U);
  EXPECT_EQ(s.err_lost_arbitration, 1U);
  EXPECT_EQ(s.err_tx_timeout, 1U);
  EXPECT_EQ(s.err_transceiver, 1U);
  EXPECT_EQ(s.err_bus_error, 1U);
}

// ---- sim segment white-box tests (layout of sim_bus.cpp: magic u64 @0, version u32 @8,
// reserve_seq u64 @64) ---------------------------------------------------------------------------

namespace {
struct ShmView {
  void* p = nullptr;
  std::size_t n = 0;
  explicit ShmView(const std::string& bus) {
    const int fd = shm_open(("/forcefree-sim-" + bus).c_str(), O_RDWR, 0);
    if (fd < 0) return;
    struct stat st{};
    if (fstat(fd, &st) == 0) {
      n = static_cast<std::size_t>(st.st_size);
      p = mmap(nullptr, n, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
      if (p == MAP_FAILED) p = nullptr;
    }
    close(fd);
  }
  ~ShmView() {
    if (p != nullptr) munmap(p, n);
  }
  template <class T>
  T& at(std::size_t off) { return *reinterpret_cast<T*>(static_cast<char*>(p) + off); }
};
}  // namespace

TEST(SimBus, slot_of_a_writer_that_died_mid_publish_is_skipped_and_counted) {
  const std::string bus = unique_sim_name();
  std::string err;
  auto a = open_bus("sim:" + bus, {}, err);
  auto b = open_bus("sim:" + bus, {}, err);
  ASSERT_TRUE(a && b) << err;
  ShmView v(bus);
  ASSERT_NE(v.p, nullptr);
  // A "writer" reserves a sequence number and never publishes it.
  std::atomic_ref<std::uint64_t>(v.at<std::uint64_t>(64)).fetch_add(1);
  ASSERT_EQ(a->send(frame(0x2A)), SendStatus::Ok);
  can_frame f{};
  const auto t0 = Clock::now();
  ASSERT_EQ(b->receive(f, t0 + 1s), RecvStatus::Ok);
  EXPECT_EQ(f.can_id, 0x2AU);
  EXPECT_GE(Clock::now() - t0, 40ms);  // waited for the stalled slot first
  EXPECT_EQ(b->counters().dropped, 1U);
  (void)unlink_sim_bus(bus, err);
}

TEST(SimBus, segment_of_another_layout_version_is_refused_until_unlinked) {
  const std::string bus = unique_sim_name();
  std::string err;
  { auto a = open_bus("sim:" + bus, {}, err); ASSERT_TRUE(a) << err; }
  {
    ShmView v(bus);
    ASSERT_NE(v.p, nullptr);
    v.at<std::uint32_t>(8) = 999;
  }
  EXPECT_FALSE(open_bus("sim:" + bus, {}, err));
  EXPECT_NE(err.find("layout version 999"), std::string::npos) << err;
  EXPECT_NE(err.find("unlink_sim_bus"), std::string::npos) << err;
  ASSERT_TRUE(unlink_sim_bus("sim:" + bus, err)) << err;
  auto again = open_bus("sim:" + bus, {}, err);
  EXPECT_TRUE(again) << err;
  (void)unlink_sim_bus(bus, err);
}
