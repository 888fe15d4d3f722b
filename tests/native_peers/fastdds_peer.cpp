// A ROS 2-convention DDS peer on Fast DDS 2.9 (C++, types from fastddsgen): publishes or
// subscribes one topic as rmw_fastrtps would (topic rt/..., type pkg::msg::dds_::Name_, XCDR1
// with fastddsgen's CDR), on loopback only. Usage: see PEER_USAGE in peer_common.h.
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>
#include <fastrtps/utils/IPLocator.h>

#include <unistd.h>

#include <memory>
#include <string>

#include "peer_common.h"

using namespace eprosima::fastdds::dds;

#define PEER_STR(v) std::string(v)

struct peer_type {
    const char *ros_name;
    const char *dds_name;
    TopicDataType *(*make)();
    void (*json)(FILE *, const void *);
    int (*set)(void *, const char *, const char *);
};

#include "types_fastdds.inc"

namespace {

// Loopback only: UDPv4 on 127.0.0.1 (no shared memory transport, which RustDDS lacks), and
// unicast discovery to the well-known ports of participants 0..89 on 127.0.0.1.
//
// The participant id is taken from 60..89, away from the low ids RustDDS and Cyclone pick
// first: with an automatic id, Fast DDS may move its metatraffic port when it is taken and
// end up holding only the user-data port of a low id. A RustDDS participant that then gets
// that id listens for user data on another port but still advertises the well-known one for
// its writers (rustdds 0.15 DiscoveredWriterData::new), so their ACKNACKs never arrive.
DomainParticipantQos participant_qos() {
    DomainParticipantQos q;
    q.name("radar_native_peer");
    q.wire_protocol().participant_id = 60 + static_cast<int32_t>(getpid() % 30);
    auto udp = std::make_shared<eprosima::fastdds::rtps::UDPv4TransportDescriptor>();
    udp->interfaceWhiteList.push_back("127.0.0.1");
    udp->maxInitialPeersRange = 90;
    q.transport().use_builtin_transports = false;
    q.transport().user_transports.push_back(udp);
    eprosima::fastrtps::rtps::Locator_t peer;
    eprosima::fastrtps::rtps::IPLocator::setIPv4(peer, 127, 0, 0, 1);
    peer.port = 0;  // every well-known port, up to maxInitialPeersRange
    q.wire_protocol().builtin.initialPeersList.push_back(peer);
    return q;
}

template <typename Q> void endpoint_qos(Q &q, const peer_opts &o) {
    q.reliability().kind = o.reliable ? RELIABLE_RELIABILITY_QOS : BEST_EFFORT_RELIABILITY_QOS;
    q.durability().kind = o.transient_local ? TRANSIENT_LOCAL_DURABILITY_QOS : VOLATILE_DURABILITY_QOS;
    q.history().kind = KEEP_LAST_HISTORY_QOS;
    q.history().depth = o.depth;
}

int run_pub(const peer_opts &o, const peer_type &t, DomainParticipant *pp, Topic *topic, TypeSupport &ts) {
    DataWriterQos q = DATAWRITER_QOS_DEFAULT;
    endpoint_qos(q, o);
    q.representation().m_value.assign(1, XCDR_DATA_REPRESENTATION);
    DataWriter *w = pp->create_publisher(PUBLISHER_QOS_DEFAULT)->create_datawriter(topic, q);
    if (!w) {
        fprintf(stderr, "peer: cannot create the writer of %s\n", o.topic);
        return PEER_ERROR;
    }
    void *sample = ts->createData();
    for (int i = 0; i < o.nassign; i++) {
        char *eq = strchr(o.assign[i], '=');
        *eq = '\0';
        if (t.set(sample, o.assign[i], eq + 1)) {
            fprintf(stderr, "peer: %s has no field %s taking the value '%s'\n", o.type, o.assign[i], eq + 1);
            return PEER_USAGE_ERROR;
        }
    }
    double deadline = peer_now() + o.timeout_s;
    PublicationMatchedStatus st;
    do {
        w->get_publication_matched_status(st);
        if (st.current_count > 0) break;
        peer_sleep(0.01);
    } while (peer_now() < deadline && !peer_stop);
    if (st.current_count == 0) {
        fprintf(stderr, "peer: no reader of %s matched within %g s\n", o.topic, o.timeout_s);
        return PEER_TIMEOUT;
    }
    fprintf(stderr, "peer: matched %d reader(s) of %s\n", st.current_count, o.topic);
    long n = 0;
    for (; (o.count == 0 || n < o.count) && !peer_stop; n++) {
        if (n) peer_sleep(o.interval_s);
        if (!w->write(sample)) {
            fprintf(stderr, "peer: write on %s failed\n", o.topic);
            return PEER_ERROR;
        }
    }
    fprintf(stderr, "peer: wrote %ld sample(s) on %s\n", n, o.topic);
    if (o.reliable && !peer_stop) w->wait_for_acknowledgments(eprosima::fastrtps::Duration_t(5, 0));
    ts->deleteData(sample);
    return PEER_OK;
}

int run_sub(const peer_opts &o, const peer_type &t, DomainParticipant *pp, Topic *topic, TypeSupport &ts) {
    DataReaderQos q = DATAREADER_QOS_DEFAULT;
    endpoint_qos(q, o);
    q.type_consistency().representation.m_value.assign(1, XCDR_DATA_REPRESENTATION);
    DataReader *r = pp->create_subscriber(SUBSCRIBER_QOS_DEFAULT)->create_datareader(topic, q);
    if (!r) {
        fprintf(stderr, "peer: cannot create the reader of %s\n", o.topic);
        return PEER_ERROR;
    }
    fprintf(stderr, "peer: reading %s\n", o.topic);
    void *sample = ts->createData();
    double deadline = peer_now() + o.timeout_s;
    int matched = 0;
    long got = 0;
    while (!peer_stop && (o.count == 0 || got < o.count) && peer_now() < deadline) {
        SubscriptionMatchedStatus st;
        r->get_subscription_matched_status(st);
        if (st.current_count > matched)
            fprintf(stderr, "peer: matched %d writer(s) of %s\n", st.current_count, o.topic);
        matched = st.current_count;
        SampleInfo info;
        if (r->take_next_sample(sample, &info) != ReturnCode_t::RETCODE_OK) {
            peer_sleep(0.005);
            continue;
        }
        if (!info.valid_data) continue;
        printf("{\"topic\":");
        json_s(stdout, o.topic);
        printf(",\"type\":");
        json_s(stdout, o.type);
        printf(",\"message\":");
        t.json(stdout, sample);
        printf("}\n");
        fflush(stdout);
        got++;
    }
    ts->deleteData(sample);
    if (o.count && got < o.count && !peer_stop) {
        fprintf(stderr, "peer: %ld of %ld sample(s) on %s within %g s\n", got, o.count, o.topic, o.timeout_s);
        return PEER_TIMEOUT;
    }
    return PEER_OK;
}

}  // namespace

int main(int argc, char **argv) {
    peer_opts o;
    int rc = peer_parse_args(argc, argv, &o);
    if (rc) return rc;
    const peer_type *t = nullptr;
    for (const auto &e : peer_types)
        if (!strcmp(e.ros_name, o.type)) t = &e;
    if (!t) {
        fprintf(stderr, "peer: unknown type %s; known:", o.type);
        for (const auto &e : peer_types) fprintf(stderr, " %s", e.ros_name);
        fputc('\n', stderr);
        return PEER_USAGE_ERROR;
    }
    peer_install_signals();
    setvbuf(stdout, nullptr, _IOLBF, 0);
    auto *factory = DomainParticipantFactory::get_instance();
    DomainParticipant *pp = factory->create_participant(o.domain, participant_qos());
    if (!pp) {
        fprintf(stderr, "peer: cannot create a participant on domain %d\n", o.domain);
        return PEER_ERROR;
    }
    // fastddsgen names the type radar_msgs::msg::Observation; ROS 2 registers it as
    // radar_msgs::msg::dds_::Observation_ (what rmw_fastrtps' type support is named).
    TopicDataType *type = t->make();
    type->setName(t->dds_name);
    TypeSupport ts(type);
    Topic *topic = nullptr;
    if (ts.register_type(pp) != ReturnCode_t::RETCODE_OK ||
        !(topic = pp->create_topic(o.dds_topic, t->dds_name, TOPIC_QOS_DEFAULT))) {
        fprintf(stderr, "peer: cannot create topic %s of type %s\n", o.dds_topic, t->dds_name);
        return PEER_ERROR;
    }
    rc = o.pub ? run_pub(o, *t, pp, topic, ts) : run_sub(o, *t, pp, topic, ts);
    pp->delete_contained_entities();
    factory->delete_participant(pp);
    return rc;
}
