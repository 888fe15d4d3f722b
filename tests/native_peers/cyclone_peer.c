/* A ROS 2-convention DDS peer on Cyclone DDS 0.10 (C, types from idlc): publishes or
 * subscribes one topic as rmw_cyclonedds would (topic rt/..., type pkg::msg::dds_::Name_,
 * XCDR1), on loopback only. Usage: see PEER_USAGE in peer_common.h.
 *
 * DDS Security as rmw_cyclonedds configures it: with ROS_SECURITY_ENABLE=true the participant
 * loads Cyclone's builtin plugins (from PEER_SECURITY_LIB_DIR, the folder of
 * libdds_security_auth.so) with the files of enclave ROS_SECURITY_ENCLAVE_OVERRIDE of the
 * keystore ROS_SECURITY_KEYSTORE (the peer has no --ros-args). */
#include <dds/dds.h>
#include <stdbool.h>
#include <unistd.h>

#include "peer_common.h"

/* A sequence of idlc's C mapping grown by one zeroed element; evaluates to its address. */
#define PEER_SEQ_GROW(s)                                                                 \
    ((s)._buffer = dds_realloc((s)._buffer, ((s)._length + 1) * sizeof *(s)._buffer),   \
     memset(&(s)._buffer[(s)._length], 0, sizeof *(s)._buffer), (s)._release = true,     \
     (s)._maximum = (s)._length + 1, &(s)._buffer[(s)._length++])
#define PEER_STR(v) dds_string_dup(v)

struct peer_type {
    const char *ros_name;
    const char *dds_name;
    const dds_topic_descriptor_t *desc;
    void (*json)(FILE *, const void *);
    int (*set)(void *, const char *, const char *);
};

#include "types_cyclone.inc"

/* Loopback only, no multicast, unicast discovery to 127.0.0.1 (as the tests' nodes run). */
static const char *CONFIG =
    "<CycloneDDS><Domain id=\"any\"><General><Interfaces><NetworkInterface name=\"lo\"/>"
    "</Interfaces><AllowMulticast>false</AllowMulticast></General><Discovery>"
    "<ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>30</MaxAutoParticipantIndex>"
    "<Peers><Peer address=\"127.0.0.1\"/></Peers></Discovery></Domain></CycloneDDS>";

#ifndef PEER_SECURITY_LIB_DIR
#define PEER_SECURITY_LIB_DIR "/usr/lib/x86_64-linux-gnu/libddsc0debian"
#endif

/* The enclave's files and the plugins as participant properties (dds.sec.*); 0 when security
 * is off, 1 when set, -1 (after saying why) when the environment is incomplete. */
static int peer_security(dds_qos_t *qos) {
    static const struct { const char *prop, *file; } files[] = {
        {"dds.sec.auth.identity_ca", "identity_ca.cert.pem"},
        {"dds.sec.auth.identity_certificate", "cert.pem"},
        {"dds.sec.auth.private_key", "key.pem"},
        {"dds.sec.access.permissions_ca", "permissions_ca.cert.pem"},
        {"dds.sec.access.governance", "governance.p7s"},
        {"dds.sec.access.permissions", "permissions.p7s"},
    };
    static const struct { const char *kind, *lib, *init, *fini; } plugins[] = {
        {"auth", "libdds_security_auth.so", "init_authentication", "finalize_authentication"},
        {"crypto", "libdds_security_crypto.so", "init_crypto", "finalize_crypto"},
        {"access", "libdds_security_ac.so", "init_access_control", "finalize_access_control"},
    };
    const char *on = getenv("ROS_SECURITY_ENABLE");
    const char *ks = getenv("ROS_SECURITY_KEYSTORE");
    const char *enclave = getenv("ROS_SECURITY_ENCLAVE_OVERRIDE");
    char buf[1024];
    size_t i;
    if (!on || strcmp(on, "true")) return 0;
    if (!ks || !*ks || !enclave || enclave[0] != '/') {
        fprintf(stderr, "peer: ROS_SECURITY_ENABLE=true needs ROS_SECURITY_KEYSTORE and "
                        "ROS_SECURITY_ENCLAVE_OVERRIDE (/enclave/name)\n");
        return -1;
    }
    for (i = 0; i < sizeof files / sizeof files[0]; i++) {
        snprintf(buf, sizeof buf, "file:%s/enclaves%s/%s", ks, enclave, files[i].file);
        if (access(buf + 5, R_OK)) {
            fprintf(stderr, "peer: enclave %s: missing %s\n", enclave, buf + 5);
            return -1;
        }
        dds_qset_prop(qos, files[i].prop, buf);
    }
    for (i = 0; i < sizeof plugins / sizeof plugins[0]; i++) {
        char name[64];
        snprintf(buf, sizeof buf, "%s/%s", PEER_SECURITY_LIB_DIR, plugins[i].lib);
        snprintf(name, sizeof name, "dds.sec.%s.library.path", plugins[i].kind);
        dds_qset_prop(qos, name, buf);
        snprintf(name, sizeof name, "dds.sec.%s.library.init", plugins[i].kind);
        dds_qset_prop(qos, name, plugins[i].init);
        snprintf(name, sizeof name, "dds.sec.%s.library.finalize", plugins[i].kind);
        dds_qset_prop(qos, name, plugins[i].fini);
    }
    fprintf(stderr, "peer: DDS Security on, enclave %s\n", enclave);
    return 1;
}

#define CHECK(x)                                                                          \
    do {                                                                                  \
        if ((x) < 0) {                                                                    \
            fprintf(stderr, "peer: %s failed: %s\n", #x, dds_strretcode((dds_return_t)(x))); \
            return PEER_ERROR;                                                            \
        }                                                                                 \
    } while (0)

static int run_pub(const struct peer_opts *o, const struct peer_type *t, dds_entity_t pp,
                   dds_entity_t topic, const dds_qos_t *qos) {
    dds_entity_t w = dds_create_writer(pp, topic, qos, NULL);
    void *sample = dds_alloc(t->desc->m_size);
    double deadline = peer_now() + o->timeout_s;
    dds_publication_matched_status_t st;
    long n;
    int i;
    CHECK(w);
    for (i = 0; i < o->nassign; i++) {
        char *eq = strchr(o->assign[i], '=');
        *eq = '\0';
        if (t->set(sample, o->assign[i], eq + 1)) {
            fprintf(stderr, "peer: %s has no field %s taking the value '%s'\n", o->type, o->assign[i], eq + 1);
            return PEER_USAGE_ERROR;
        }
    }
    do {
        CHECK(dds_get_publication_matched_status(w, &st));
        if (st.current_count > 0) break;
        peer_sleep(0.01);
    } while (peer_now() < deadline && !peer_stop);
    if (st.current_count == 0) {
        fprintf(stderr, "peer: no reader of %s matched within %g s\n", o->topic, o->timeout_s);
        return PEER_TIMEOUT;
    }
    fprintf(stderr, "peer: matched %u reader(s) of %s\n", (unsigned)st.current_count, o->topic);
    for (n = 0; (o->count == 0 || n < o->count) && !peer_stop; n++) {
        if (n) peer_sleep(o->interval_s);
        CHECK(dds_write(w, sample));
    }
    fprintf(stderr, "peer: wrote %ld sample(s) on %s\n", n, o->topic);
    if (o->reliable && !peer_stop) dds_wait_for_acks(w, DDS_SECS(5));
    return PEER_OK;
}

static int run_sub(const struct peer_opts *o, const struct peer_type *t, dds_entity_t pp,
                   dds_entity_t topic, const dds_qos_t *qos) {
    dds_entity_t r = dds_create_reader(pp, topic, qos, NULL);
    double deadline = peer_now() + o->timeout_s;
    uint32_t matched = 0;
    long got = 0;
    CHECK(r);
    fprintf(stderr, "peer: reading %s\n", o->topic);
    while (!peer_stop && (o->count == 0 || got < o->count) && peer_now() < deadline) {
        void *samples[1] = {NULL};
        dds_sample_info_t info;
        dds_subscription_matched_status_t st;
        dds_return_t n;
        CHECK(dds_get_subscription_matched_status(r, &st));
        if (st.current_count > matched)
            fprintf(stderr, "peer: matched %u writer(s) of %s\n", (unsigned)st.current_count, o->topic);
        matched = st.current_count;
        n = dds_take(r, samples, &info, 1, 1);
        CHECK(n);
        if (n == 0) {
            peer_sleep(0.005);
            continue;
        }
        if (info.valid_data) {
            printf("{\"topic\":");
            json_s(stdout, o->topic);
            printf(",\"type\":");
            json_s(stdout, o->type);
            printf(",\"message\":");
            t->json(stdout, samples[0]);
            printf("}\n");
            fflush(stdout);
            got++;
        }
        dds_return_loan(r, samples, n);
    }
    if (o->count && got < o->count && !peer_stop) {
        fprintf(stderr, "peer: %ld of %ld sample(s) on %s within %g s\n", got, o->count, o->topic, o->timeout_s);
        return PEER_TIMEOUT;
    }
    return PEER_OK;
}

int main(int argc, char **argv) {
    struct peer_opts o;
    const struct peer_type *t = NULL;
    size_t i;
    int rc = peer_parse_args(argc, argv, &o);
    dds_entity_t dom, pp, topic;
    dds_qos_t *qos, *pqos;
    dds_data_representation_id_t xcdr1 = DDS_DATA_REPRESENTATION_XCDR1;
    if (rc) return rc;
    for (i = 0; i < sizeof peer_types / sizeof peer_types[0]; i++)
        if (!strcmp(peer_types[i].ros_name, o.type)) t = &peer_types[i];
    if (!t) {
        fprintf(stderr, "peer: unknown type %s; known:", o.type);
        for (i = 0; i < sizeof peer_types / sizeof peer_types[0]; i++) fprintf(stderr, " %s", peer_types[i].ros_name);
        fputc('\n', stderr);
        return PEER_USAGE_ERROR;
    }
    peer_install_signals();
    CHECK(dom = dds_create_domain((dds_domainid_t)o.domain, CONFIG));
    pqos = dds_create_qos();
    if (peer_security(pqos) < 0) return PEER_USAGE_ERROR;
    CHECK(pp = dds_create_participant((dds_domainid_t)o.domain, pqos, NULL));
    dds_delete_qos(pqos);
    {
        /* idlc names the type radar_msgs::msg::Observation; ROS 2 registers it as
         * radar_msgs::msg::dds_::Observation_ (idlc -t: no XTypes type information, so
         * matching is by that name, as with rmw_cyclonedds). */
        const dds_topic_descriptor_t *g = t->desc;
        dds_topic_descriptor_t desc = {g->m_size, g->m_align, g->m_flagset,
                                       g->m_nkeys, t->dds_name, g->m_keys, g->m_nops, g->m_ops, g->m_meta,
                                       g->type_information, g->type_mapping, g->restrict_data_representation};
        CHECK(topic = dds_create_topic(pp, &desc, o.dds_topic, NULL, NULL));
    }
    qos = dds_create_qos();
    dds_qset_reliability(qos, o.reliable ? DDS_RELIABILITY_RELIABLE : DDS_RELIABILITY_BEST_EFFORT, DDS_SECS(1));
    dds_qset_durability(qos, o.transient_local ? DDS_DURABILITY_TRANSIENT_LOCAL : DDS_DURABILITY_VOLATILE);
    dds_qset_history(qos, DDS_HISTORY_KEEP_LAST, o.depth);
    dds_qset_data_representation(qos, 1, &xcdr1);
    setvbuf(stdout, NULL, _IOLBF, 0);
    rc = o.pub ? run_pub(&o, t, pp, topic, qos) : run_sub(&o, t, pp, topic, qos);
    dds_delete_qos(qos);
    dds_delete(dom);
    return rc;
}
