// A ROS 2 peer made of eProsima Fast DDS 2.x alone, speaking on the wire as
// rmw_fastrtps_cpp (ROS 2's default rmw) does: `rt/` topics, `rq/`+`rr/`
// services with the client's reply-reader GUID in the related sample identity
// of each request (the "Enhanced" service mapping), ROS 2 type names.
//
// All DDS traffic stays on 127.0.0.1: only a UDPv4 transport limited to
// 127.0.0.1, no shared memory, no multicast, unicast discovery to the ports of
// participant indices 0..11 of the domain.
//
// stdout: machine-readable lines; stderr: logs. Exit 0 on success, 1 on
// failure, 2 on a bad command line. Every wait has a timeout.
//
//   peer stream --domain D --input samples.csv --output attitudes.csv
//        [--rate 1000] [--timeout 30] [--topic /imu/data_raw]
//        [--attitude-topic /attitude] [--match-timeout 20] [--expect N]
//   peer trigger --domain D --service /tiltcal_correct/reload [--timeout 20]
//   peer get-param --domain D --node /tiltcal_correct --name NAME [--timeout 20]
//   peer set-param --domain D --node /tiltcal_correct --name NAME
//        (--double X | --int N | --bool true|false | --string S) [--timeout 20]

#include "gen/types.h"
#include "gen/typesPubSubTypes.h"

#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/log/Log.hpp>
#include <fastdds/dds/log/StdoutErrConsumer.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <fastdds/rtps/common/WriteParams.h>
#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>
#include <fastrtps/utils/IPLocator.h>

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

using namespace eprosima::fastdds::dds;
using eprosima::fastrtps::Duration_t;
using eprosima::fastrtps::rtps::IPLocator;
using eprosima::fastrtps::rtps::Locator_t;
using eprosima::fastrtps::rtps::SequenceNumber_t;
using eprosima::fastrtps::rtps::WriteParams;
using Clock = std::chrono::steady_clock;

namespace {

constexpr int kMaxParticipantIndex = 11;  // initial peers: indices 0..11

// ---------------------------------------------------------------- logging

template <typename... A>
void log(const char* fmt, A... a)
{
    std::fprintf(stderr, "fastdds_peer: ");
    std::fprintf(stderr, fmt, a...);
    std::fputc('\n', stderr);
}

const char* const kUsage =
        "usage: peer stream --domain D --input CSV --output CSV [--rate HZ] [--timeout S]\n"
        "                   [--topic /imu/data_raw] [--attitude-topic /attitude]\n"
        "                   [--match-timeout S] [--expect N]\n"
        "       peer trigger --domain D --service /node/reload [--timeout S]\n"
        "       peer get-param --domain D --node /node --name NAME [--timeout S]\n"
        "       peer set-param --domain D --node /node --name NAME\n"
        "                      (--double X | --int N | --bool B | --string S) [--timeout S]\n";

[[noreturn]] void usage(const std::string& e)
{
    std::fprintf(stderr, "fastdds_peer: error: %s\n%s", e.c_str(), kUsage);
    std::exit(2);
}

// ---------------------------------------------------------------- options

struct Options
{
    std::map<std::string, std::string> values;

    static Options parse(int argc, char** argv, int first, const std::set<std::string>& known)
    {
        Options o;
        for (int i = first; i < argc; ++i)
        {
            std::string a = argv[i];
            if (a.rfind("--", 0) != 0 || known.count(a.substr(2)) == 0)
            {
                usage("unknown argument `" + a + "`");
            }
            if (i + 1 >= argc)
            {
                usage("`" + a + "` needs a value");
            }
            o.values[a.substr(2)] = argv[++i];
        }
        return o;
    }

    // ROS_DOMAIN_ID: 0..232 keeps every port of indices 0..11 below 65536.
    uint32_t domain() const
    {
        const double d = num("domain");
        if (d < 0 || d > 232 || d != std::floor(d))
        {
            usage("--domain: an integer in 0..232, not `" + values.at("domain") + "`");
        }
        return static_cast<uint32_t>(d);
    }

    bool has(const std::string& k) const
    {
        return values.count(k) != 0;
    }

    std::string str(const std::string& k, const std::optional<std::string>& def = std::nullopt) const
    {
        auto it = values.find(k);
        if (it != values.end())
        {
            return it->second;
        }
        if (!def)
        {
            usage("--" + k + " is required");
        }
        return *def;
    }

    double num(const std::string& k, std::optional<double> def = std::nullopt) const
    {
        if (!has(k))
        {
            if (!def)
            {
                usage("--" + k + " is required");
            }
            return *def;
        }
        const std::string& s = values.at(k);
        char* end = nullptr;
        double v = std::strtod(s.c_str(), &end);
        if (s.empty() || *end != '\0' || !std::isfinite(v))
        {
            usage("--" + k + ": not a number: `" + s + "`");
        }
        return v;
    }
};

// ---------------------------------------------------------------- formatting

std::string shortest(double v)
{
    char buf[64];
    auto r = std::to_chars(buf, buf + sizeof(buf), v);
    return std::string(buf, r.ptr);
}

std::string g17(double v)
{
    char buf[64];
    std::snprintf(buf, sizeof(buf), "%.17g", v);
    return buf;
}

// `/a/b` -> `a/b`: ROS 2 names on DDS carry no leading slash after the prefix.
std::string strip_slash(std::string n)
{
    while (!n.empty() && n.front() == '/')
    {
        n.erase(n.begin());
    }
    return n;
}

double seconds_left(Clock::time_point deadline)
{
    return std::chrono::duration<double>(deadline - Clock::now()).count();
}

// ---------------------------------------------------------------- DDS set-up

// The participant, loopback only, and the entities made on it; deleted in order.
class Participant
{
public:
    explicit Participant(uint32_t domain)
        : domain_(domain)
    {
        DomainParticipantQos qos = PARTICIPANT_QOS_DEFAULT;
        qos.name("tiltcal_fastdds_peer");
        auto& transport = qos.transport();
        transport.use_builtin_transports = false;  // no shared memory, no default UDP on every NIC
        auto udp = std::make_shared<eprosima::fastdds::rtps::UDPv4TransportDescriptor>();
        udp->interfaceWhiteList.push_back("127.0.0.1");
        transport.user_transports.push_back(udp);

        auto& wire = qos.wire_protocol();
        Locator_t meta;
        IPLocator::setIPv4(meta, 127, 0, 0, 1);
        meta.port = 0;  // Fast DDS fills in 7400+250d+10+2i
        wire.builtin.metatrafficUnicastLocatorList.push_back(meta);
        Locator_t user;
        IPLocator::setIPv4(user, 127, 0, 0, 1);
        user.port = 0;  // 7400+250d+11+2i
        wire.default_unicast_locator_list.push_back(user);
        wire.builtin.metatrafficMulticastLocatorList.clear();
        wire.default_multicast_locator_list.clear();
        wire.builtin.avoid_builtin_multicast = true;
        for (int i = 0; i <= kMaxParticipantIndex; ++i)
        {
            Locator_t peer;
            IPLocator::setIPv4(peer, 127, 0, 0, 1);
            peer.port = 7400 + 250 * domain + 10 + 2 * i;
            wire.builtin.initialPeersList.push_back(peer);
        }

        participant_ = DomainParticipantFactory::get_instance()->create_participant(domain, qos);
        if (participant_ == nullptr)
        {
            throw std::runtime_error("cannot create a participant on domain " + std::to_string(domain));
        }
        publisher_ = participant_->create_publisher(PUBLISHER_QOS_DEFAULT);
        subscriber_ = participant_->create_subscriber(SUBSCRIBER_QOS_DEFAULT);
        if (publisher_ == nullptr || subscriber_ == nullptr)
        {
            throw std::runtime_error("cannot create publisher/subscriber");
        }
        log("participant %s on domain %u, 127.0.0.1 only",
                guid_str(participant_->guid()).c_str(), domain);
    }

    ~Participant()
    {
        participant_->delete_contained_entities();
        DomainParticipantFactory::get_instance()->delete_participant(participant_);
    }

    Participant(const Participant&) = delete;
    Participant& operator =(const Participant&) = delete;

    Topic* topic(const std::string& name, TypeSupport type)
    {
        const std::string type_name = type.get_type_name();
        if (participant_->find_type(type_name).empty())
        {
            if (type.register_type(participant_) != ReturnCode_t::RETCODE_OK)
            {
                throw std::runtime_error("cannot register type " + type_name);
            }
        }
        Topic* t = participant_->create_topic(name, type_name, TOPIC_QOS_DEFAULT);
        if (t == nullptr)
        {
            throw std::runtime_error("cannot create topic " + name);
        }
        return t;
    }

    DataWriter* writer(Topic* t, const DataWriterQos& qos)
    {
        DataWriter* w = publisher_->create_datawriter(t, qos);
        if (w == nullptr)
        {
            throw std::runtime_error("cannot create a writer on " + t->get_name());
        }
        return w;
    }

    DataReader* reader(Topic* t, const DataReaderQos& qos)
    {
        DataReader* r = subscriber_->create_datareader(t, qos);
        if (r == nullptr)
        {
            throw std::runtime_error("cannot create a reader on " + t->get_name());
        }
        return r;
    }

    static std::string guid_str(const eprosima::fastrtps::rtps::GUID_t& g)
    {
        std::ostringstream s;
        s << g;
        return s.str();
    }

private:
    uint32_t domain_;
    DomainParticipant* participant_ = nullptr;
    Publisher* publisher_ = nullptr;
    Subscriber* subscriber_ = nullptr;
};

DataWriterQos writer_qos(bool keep_all, int32_t depth)
{
    DataWriterQos q = DATAWRITER_QOS_DEFAULT;
    q.reliability().kind = RELIABLE_RELIABILITY_QOS;
    q.reliability().max_blocking_time = Duration_t(5, 0);
    q.durability().kind = VOLATILE_DURABILITY_QOS;
    q.history().kind = keep_all ? KEEP_ALL_HISTORY_QOS : KEEP_LAST_HISTORY_QOS;
    q.history().depth = depth;
    q.resource_limits().max_instances = 1;
    q.resource_limits().max_samples = std::max(depth, 16);
    q.resource_limits().max_samples_per_instance = std::max(depth, 16);
    q.resource_limits().allocated_samples = std::min(std::max(depth, 16), 1000);
    q.data_sharing().off();
    q.publish_mode().kind = SYNCHRONOUS_PUBLISH_MODE;
    return q;
}

DataReaderQos reader_qos(int32_t depth)
{
    DataReaderQos q = DATAREADER_QOS_DEFAULT;
    q.reliability().kind = RELIABLE_RELIABILITY_QOS;
    q.durability().kind = VOLATILE_DURABILITY_QOS;
    q.history().kind = KEEP_LAST_HISTORY_QOS;
    q.history().depth = depth;
    q.resource_limits().max_instances = 1;
    q.resource_limits().max_samples = std::max(depth, 16);
    q.resource_limits().max_samples_per_instance = std::max(depth, 16);
    q.resource_limits().allocated_samples = std::min(std::max(depth, 16), 1000);
    q.data_sharing().off();
    return q;
}

int writer_matches(DataWriter* w)
{
    PublicationMatchedStatus s;
    w->get_publication_matched_status(s);
    return s.current_count;
}

int reader_matches(DataReader* r)
{
    SubscriptionMatchedStatus s;
    r->get_subscription_matched_status(s);
    return s.current_count;
}

// Waits until every writer and reader has at least one match.
bool wait_matched(const std::vector<DataWriter*>& ws, const std::vector<DataReader*>& rs,
        Clock::time_point deadline)
{
    while (Clock::now() < deadline)
    {
        bool all = true;
        for (auto* w : ws)
        {
            all = all && writer_matches(w) > 0;
        }
        for (auto* r : rs)
        {
            all = all && reader_matches(r) > 0;
        }
        if (all)
        {
            return true;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return false;
}

// ---------------------------------------------------------------- services

// One service call as rmw_fastrtps_cpp makes it. The request carries the
// reply reader's GUID as writer_guid of its related sample identity (and an
// unknown sequence number); the server answers with related sample identity =
// (that GUID, the request's sequence number). Resends every second until a
// reply that belongs to one of our requests arrives.
template <typename Req, typename ReqType, typename Resp, typename RespType>
std::optional<Resp> call(Participant& p, const std::string& service, Req request, double timeout_s)
{
    const Clock::time_point deadline = Clock::now() +
            std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(timeout_s));
    const std::string base = strip_slash(service);
    Topic* rq = p.topic("rq/" + base + "Request", TypeSupport(new ReqType()));
    Topic* rr = p.topic("rr/" + base + "Reply", TypeSupport(new RespType()));
    DataReader* reader = p.reader(rr, reader_qos(10));
    DataWriter* writer = p.writer(rq, writer_qos(false, 10));
    log("service %s: request writer %s, reply reader %s", service.c_str(),
            Participant::guid_str(writer->guid()).c_str(),
            Participant::guid_str(reader->guid()).c_str());

    // As rclcpp's wait_for_service: both directions matched.
    const Clock::time_point t0 = Clock::now();
    if (!wait_matched({writer}, {reader}, deadline))
    {
        log("service %s: no server matched within %.1f s (request writer %d, reply reader %d matches)",
                service.c_str(), timeout_s, writer_matches(writer), reader_matches(reader));
        return std::nullopt;
    }
    log("service %s: server matched after %.3f s", service.c_str(),
            std::chrono::duration<double>(Clock::now() - t0).count());

    std::set<SequenceNumber_t> sent;
    Clock::time_point next_send = Clock::now();
    int attempts = 0;
    while (Clock::now() < deadline)
    {
        if (Clock::now() >= next_send)
        {
            WriteParams params;
            params.related_sample_identity().writer_guid(reader->guid());
            if (!writer->write(&request, params))
            {
                log("service %s: write failed", service.c_str());
                return std::nullopt;
            }
            sent.insert(params.sample_identity().sequence_number());
            ++attempts;
            log("service %s: request %d sent, sample identity %s #%lld", service.c_str(), attempts,
                    Participant::guid_str(params.sample_identity().writer_guid()).c_str(),
                    static_cast<long long>(params.sample_identity().sequence_number().to64long()));
            next_send = Clock::now() + std::chrono::seconds(1);
        }
        double wait = std::min(seconds_left(next_send), seconds_left(deadline));
        if (wait > 0 && !reader->wait_for_unread_message(Duration_t(wait)))
        {
            continue;
        }
        Resp reply;
        SampleInfo info;
        while (reader->take_next_sample(&reply, &info) == ReturnCode_t::RETCODE_OK)
        {
            if (!info.valid_data)
            {
                continue;
            }
            const auto& related = info.related_sample_identity;
            const bool ours = (related.writer_guid() == reader->guid() ||
                    related.writer_guid() == writer->guid()) &&
                    sent.count(related.sequence_number()) != 0;
            log("service %s: reply for %s #%lld (%s), %.3f s after the match", service.c_str(),
                    Participant::guid_str(related.writer_guid()).c_str(),
                    static_cast<long long>(related.sequence_number().to64long()),
                    ours ? "ours" : "not ours, ignored",
                    std::chrono::duration<double>(Clock::now() - t0).count());
            if (ours)
            {
                return reply;
            }
        }
    }
    log("service %s: no reply within %.1f s after %d request(s)", service.c_str(), timeout_s, attempts);
    return std::nullopt;
}

namespace rcl = rcl_interfaces::msg::dds_;
namespace rcls = rcl_interfaces::srv::dds_;

std::string value_text(const rcl::ParameterValue_& v)
{
    auto join = [](const auto& items, auto fmt) {
        std::string s = "[";
        for (size_t i = 0; i < items.size(); ++i)
        {
            s += (i ? "," : "") + fmt(items[i]);
        }
        return s + "]";
    };
    switch (v.type())
    {
        case 0: return "";
        case 1: return v.bool_value() ? "true" : "false";
        case 2: return std::to_string(v.integer_value());
        case 3: return shortest(v.double_value());
        case 4: return v.string_value();
        case 5: return join(v.byte_array_value(), [](uint8_t b) { return std::to_string(b); });
        case 6: return join(v.bool_array_value(), [](bool b) { return std::string(b ? "true" : "false"); });
        case 7: return join(v.integer_array_value(), [](int64_t i) { return std::to_string(i); });
        case 8: return join(v.double_array_value(), [](double d) { return shortest(d); });
        case 9: return join(v.string_array_value(), [](const std::string& s) { return s; });
        default: return "";
    }
}

// ---------------------------------------------------------------- subcommands

int cmd_trigger(const Options& o)
{
    const std::string service = o.str("service");
    const double timeout = o.num("timeout", 20);
    Participant p(o.domain());
    std_srvs::srv::dds_::Trigger_Request_ req;
    auto reply = call<std_srvs::srv::dds_::Trigger_Request_, std_srvs::srv::dds_::Trigger_Request_PubSubType,
                    std_srvs::srv::dds_::Trigger_Response_, std_srvs::srv::dds_::Trigger_Response_PubSubType>(
        p, service, req, timeout);
    if (!reply)
    {
        return 1;
    }
    std::cout << "success=" << (reply->success() ? "true" : "false") << "\n"
              << "message=" << reply->message() << std::endl;
    return 0;
}

int cmd_get_param(const Options& o)
{
    const std::string service = o.str("node") + "/get_parameters";
    const std::string name = o.str("name");
    const double timeout = o.num("timeout", 20);
    Participant p(o.domain());
    rcls::GetParameters_Request_ req;
    req.names().push_back(name);
    auto reply = call<rcls::GetParameters_Request_, rcls::GetParameters_Request_PubSubType,
                    rcls::GetParameters_Response_, rcls::GetParameters_Response_PubSubType>(
        p, service, req, timeout);
    if (!reply)
    {
        return 1;
    }
    if (reply->values().size() != 1)
    {
        log("get_parameters: %zu values for 1 name", reply->values().size());
        return 1;
    }
    const auto& v = reply->values()[0];
    std::cout << "type=" << static_cast<int>(v.type()) << "\n"
              << "value=" << value_text(v) << std::endl;
    return 0;
}

int cmd_set_param(const Options& o)
{
    rcl::ParameterValue_ value;
    int kinds = 0;
    if (o.has("double"))
    {
        value.type(3);
        value.double_value(o.num("double"));
        ++kinds;
    }
    if (o.has("int"))
    {
        const std::string s = o.str("int");
        int64_t i = 0;
        auto r = std::from_chars(s.data(), s.data() + s.size(), i);
        if (r.ec != std::errc() || r.ptr != s.data() + s.size())
        {
            usage("--int: not an integer: `" + s + "`");
        }
        value.type(2);
        value.integer_value(i);
        ++kinds;
    }
    if (o.has("bool"))
    {
        const std::string s = o.str("bool");
        if (s != "true" && s != "false")
        {
            usage("--bool: true or false, not `" + s + "`");
        }
        value.type(1);
        value.bool_value(s == "true");
        ++kinds;
    }
    if (o.has("string"))
    {
        value.type(4);
        value.string_value(o.str("string"));
        ++kinds;
    }
    if (kinds != 1)
    {
        usage("give exactly one of --double, --int, --bool, --string");
    }
    const std::string service = o.str("node") + "/set_parameters";
    const std::string name = o.str("name");
    const double timeout = o.num("timeout", 20);
    Participant p(o.domain());
    rcls::SetParameters_Request_ req;
    rcl::Parameter_ param;
    param.name(name);
    param.value(value);
    req.parameters().push_back(param);
    auto reply = call<rcls::SetParameters_Request_, rcls::SetParameters_Request_PubSubType,
                    rcls::SetParameters_Response_, rcls::SetParameters_Response_PubSubType>(
        p, service, req, timeout);
    if (!reply)
    {
        return 1;
    }
    if (reply->results().size() != 1)
    {
        log("set_parameters: %zu results for 1 parameter", reply->results().size());
        return 1;
    }
    const auto& r = reply->results()[0];
    std::cout << "successful=" << (r.successful() ? "true" : "false") << "\n"
              << "reason=" << r.reason() << std::endl;
    return 0;
}

std::vector<std::array<double, 3>> read_samples(const std::string& path)
{
    std::ifstream in(path);
    if (!in)
    {
        throw std::runtime_error("cannot read " + path);
    }
    auto split = [](const std::string& line) {
        std::vector<std::string> f;
        std::string cur;
        for (char c : line)
        {
            if (c == ',')
            {
                f.push_back(cur);
                cur.clear();
            }
            else if (c != '\r' && c != ' ')
            {
                cur += c;
            }
        }
        f.push_back(cur);
        return f;
    };
    std::string line;
    if (!std::getline(in, line))
    {
        throw std::runtime_error(path + ": empty, expected a header ax,ay,az");
    }
    auto header = split(line);
    int col[3];
    const char* names[3] = {"ax", "ay", "az"};
    for (int k = 0; k < 3; ++k)
    {
        auto it = std::find(header.begin(), header.end(), names[k]);
        if (it == header.end())
        {
            throw std::runtime_error(path + ": header has no column `" + names[k] + "`");
        }
        col[k] = static_cast<int>(it - header.begin());
    }
    std::vector<std::array<double, 3>> rows;
    size_t lineno = 1;
    while (std::getline(in, line))
    {
        ++lineno;
        if (line.empty() || line == "\r")
        {
            continue;
        }
        auto f = split(line);
        std::array<double, 3> row{};
        for (int k = 0; k < 3; ++k)
        {
            if (col[k] >= static_cast<int>(f.size()))
            {
                throw std::runtime_error(path + ":" + std::to_string(lineno) + ": too few fields");
            }
            char* end = nullptr;
            row[k] = std::strtod(f[col[k]].c_str(), &end);
            if (f[col[k]].empty() || *end != '\0')
            {
                throw std::runtime_error(path + ":" + std::to_string(lineno) + ": not a number: `" +
                              f[col[k]] + "`");
            }
        }
        rows.push_back(row);
    }
    return rows;
}

int cmd_stream(const Options& o)
{
    const uint32_t domain = o.domain();
    const std::string input = o.str("input");
    const std::string output = o.str("output");
    const double rate = o.num("rate", 1000);
    const double timeout = o.num("timeout", 30);
    const double match_timeout = o.num("match-timeout", 20);
    const std::string imu_name = "rt/" + strip_slash(o.str("topic", std::string("/imu/data_raw")));
    const std::string att_name = "rt/" + strip_slash(o.str("attitude-topic", std::string("/attitude")));
    if (rate <= 0)
    {
        usage("--rate must be positive");
    }
    const auto samples = read_samples(input);
    const size_t n = samples.size();
    const size_t expect = o.has("expect") ? static_cast<size_t>(o.num("expect")) : n;
    log("%zu samples from %s", n, input.c_str());

    Participant p(domain);
    Topic* att_topic = p.topic(att_name, TypeSupport(new tiltcal_msgs::msg::dds_::Attitude_PubSubType()));
    Topic* imu_topic = p.topic(imu_name, TypeSupport(new sensor_msgs::msg::dds_::Imu_PubSubType()));
    // The reader first, so that no attitude is missed.
    DataReader* reader = p.reader(att_topic, reader_qos(10000));
    const int32_t depth = static_cast<int32_t>(std::max<size_t>(n, 1));
    DataWriter* writer = p.writer(imu_topic, writer_qos(true, depth));

    const Clock::time_point t0 = Clock::now();
    const auto match_deadline = t0 + std::chrono::duration_cast<Clock::duration>(
        std::chrono::duration<double>(match_timeout));
    if (!wait_matched({writer}, {reader}, match_deadline))
    {
        log("no match within %.1f s: %s writer %d, %s reader %d matches", match_timeout,
                imu_name.c_str(), writer_matches(writer), att_name.c_str(), reader_matches(reader));
        std::cout << "received 0" << std::endl;
        return 1;
    }
    log("matched after %.3f s; publishing in 0.5 s", std::chrono::duration<double>(Clock::now() - t0).count());
    // The remote side may not have matched our writer yet: give it time.
    std::this_thread::sleep_for(std::chrono::milliseconds(500));

    std::map<size_t, tiltcal_msgs::msg::dds_::Attitude_> got;
    size_t stray = 0;
    auto drain = [&]() {
        tiltcal_msgs::msg::dds_::Attitude_ a;
        SampleInfo info;
        while (reader->take_next_sample(&a, &info) == ReturnCode_t::RETCODE_OK)
        {
            if (!info.valid_data)
            {
                continue;
            }
            const auto& st = a.header().stamp();
            const size_t index = static_cast<size_t>(st.sec()) * 1000000u + st.nanosec() / 1000u;
            if (index >= n || st.sec() < 0)
            {
                ++stray;
                continue;
            }
            got.emplace(index, a);
        }
    };

    const Clock::time_point start = Clock::now();
    for (size_t i = 0; i < n; ++i)
    {
        const auto due = start + std::chrono::duration_cast<Clock::duration>(
            std::chrono::duration<double>(static_cast<double>(i) / rate));
        std::this_thread::sleep_until(due);
        sensor_msgs::msg::dds_::Imu_ imu;
        imu.header().stamp().sec(static_cast<int32_t>(i / 1000000));
        imu.header().stamp().nanosec(static_cast<uint32_t>((i % 1000000) * 1000));
        imu.header().frame_id("imu_link");
        imu.orientation_covariance()[0] = -1.0;  // REP 145: no orientation estimate
        imu.linear_acceleration().x(samples[i][0]);
        imu.linear_acceleration().y(samples[i][1]);
        imu.linear_acceleration().z(samples[i][2]);
        if (!writer->write(&imu))
        {
            log("write of sample %zu failed", i);
            std::cout << "received 0" << std::endl;
            return 1;
        }
        drain();
    }
    log("published %zu samples in %.3f s", n, std::chrono::duration<double>(Clock::now() - start).count());

    const auto deadline = Clock::now() + std::chrono::duration_cast<Clock::duration>(
        std::chrono::duration<double>(timeout));
    drain();
    while (got.size() < expect && Clock::now() < deadline)
    {
        if (reader->wait_for_unread_message(Duration_t(std::min(0.1, std::max(0.0, seconds_left(deadline))))))
        {
            drain();
        }
    }
    log("%zu attitudes for %zu samples (%zu outside the stamps sent) %.3f s after the first sample",
            got.size(), n, stray, std::chrono::duration<double>(Clock::now() - start).count());

    std::ofstream out(output);
    if (!out)
    {
        log("cannot write %s", output.c_str());
        return 1;
    }
    out << "index,inclination,toolface,gravity,band,quadrant,stage,status,calibration_id\n";
    for (const auto& [index, a] : got)
    {
        out << index << ',' << g17(a.inclination()) << ',' << g17(a.toolface()) << ','
            << g17(a.gravity()) << ',' << static_cast<int>(a.band()) << ','
            << static_cast<int>(a.quadrant()) << ',' << static_cast<int>(a.stage()) << ','
            << static_cast<int>(a.status()) << ',' << a.calibration_id() << '\n';
    }
    out.close();
    if (!out)
    {
        log("cannot write %s", output.c_str());
        return 1;
    }
    std::cout << "received " << got.size() << std::endl;
    if (got.size() < expect)
    {
        log("timeout: %zu of %zu attitudes after %.1f s", got.size(), expect, timeout);
        return 1;
    }
    return 0;
}

}  // namespace

int main(int argc, char** argv)
{
    // Fast DDS logs to stdout by default: keep stdout for results.
    Log::ClearConsumers();
    Log::RegisterConsumer(std::unique_ptr<LogConsumer>(new StdoutErrConsumer()));
    Log::SetVerbosity(Log::Warning);

    if (argc < 2)
    {
        usage("no subcommand");
    }
    const std::string cmd = argv[1];
    int rc = 1;
    try
    {
        if (cmd == "stream")
        {
            rc = cmd_stream(Options::parse(argc, argv, 2,
                    {"domain", "input", "output", "rate", "timeout", "topic", "attitude-topic",
                     "match-timeout", "expect"}));
        }
        else if (cmd == "trigger")
        {
            rc = cmd_trigger(Options::parse(argc, argv, 2, {"domain", "service", "timeout"}));
        }
        else if (cmd == "get-param")
        {
            rc = cmd_get_param(Options::parse(argc, argv, 2, {"domain", "node", "name", "timeout"}));
        }
        else if (cmd == "set-param")
        {
            rc = cmd_set_param(Options::parse(argc, argv, 2,
                    {"domain", "node", "name", "double", "int", "bool", "string", "timeout"}));
        }
        else if (cmd == "--help" || cmd == "-h")
        {
            std::fputs(kUsage, stdout);
            return 0;
        }
        else
        {
            usage("unknown subcommand `" + cmd + "`");
        }
    }
    catch (const std::exception& e)
    {
        log("error: %s", e.what());
        rc = 1;
    }
    Log::Flush();
    return rc;
}
