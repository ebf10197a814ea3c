#!/bin/sh
# Generates the DDS Security material of a Paintbrush deployment with openssl: a CA, one identity
# per device (certificate and private key), the governance (everything encrypted: RTPS messages,
# discovery, liveliness, topic data) and each device's permissions by role, both signed by the CA
# (S/MIME), and per device a Cyclone profile with the paths filled in (from
# deploy/cyclonedds-secure.xml). Private keys stay in OUT; never commit them.
#
#   deploy/security/make_security.sh OUT [DEVICE:ROLE ...]
#
# Default devices: server:server mapper-glasses:mapper pose-glasses:pose-only viewer:viewer
# robot:mapper. Roles: server, mapper (frames, strokes, commands, detections), pose-only (poses,
# commands, its views), viewer (map blocks and objects, read only); a robot enrols as a mapper.
# A device's name is its client id: it may read the one-client streams (views, statuses) only in
# its own partition, "<tile>/client/<device>" (common/transport/dds_transport.h, ClientPartition),
# so names are letters, digits, '_', '.' and '-' only; the server publishes in every partition.
# Run again with new DEVICE:ROLE pairs to enrol more devices under the same CA (an existing CA in
# OUT is kept). CA_NAME (environment) names a new CA's subject, for tests that need a second,
# foreign CA.
set -eu

out=${1:?usage: make_security.sh OUT [DEVICE:ROLE ...]}
shift
[ $# -gt 0 ] || set -- server:server mapper-glasses:mapper pose-glasses:pose-only viewer:viewer \
  robot:mapper
here=$(cd "$(dirname "$0")" && pwd)
template="$here/../cyclonedds-secure.xml"
ca_name=${CA_NAME:-Paintbrush CA}
mkdir -p "$out"
out=$(cd "$out" && pwd)
umask 077

# The CA: an ECDSA P-256 key and a self-signed certificate.
if [ ! -f "$out/ca.pem" ]; then
  openssl ecparam -name prime256v1 -genkey -noout -out "$out/ca.key"
  openssl req -x509 -new -key "$out/ca.key" -sha256 -days 3650 -subj "/O=Paintbrush/CN=$ca_name" \
    -out "$out/ca.pem"
fi

# Governance: every domain DDS Security allows (0..230), discovery and liveliness encrypted, RTPS messages encrypted and
# signed, and every topic's data encrypted with access control on read and write.
cat > "$out/governance.xml" <<GOV
<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains><id_range><min>0</min><max>230</max></id_range></domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>ENCRYPT</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
          <data_protection_kind>ENCRYPT</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
GOV
openssl smime -sign -text -in "$out/governance.xml" -out "$out/governance.p7s" \
  -signer "$out/ca.pem" -inkey "$out/ca.key"

# The topics a role publishes and subscribes to (common/transport/streams.h, docs/security.md).
topics() {
  case "$1:$2" in
    server:publish) echo "pb_views pb_status pb_server_stats pb_map_blocks pb_objects" ;;
    server:subscribe) echo "pb_frames pb_view_requests pb_commands pb_members pb_detections" ;;
    mapper:publish) echo "pb_frames pb_view_requests pb_commands pb_members pb_detections" ;;
    # A pose-only client opens the detections writer too; the server refuses what it sends there
    # (its role may not send detections).
    pose-only:publish) echo "pb_view_requests pb_commands pb_members pb_detections" ;;
    mapper:subscribe | pose-only:subscribe) echo "pb_server_stats pb_objects" ;;
    # The streams whose audience is one client: a client reads them in its own partition only.
    mapper:own | pose-only:own) echo "pb_views pb_status" ;;
    server:own | viewer:own) echo "" ;;
    viewer:publish) echo "" ;;
    viewer:subscribe) echo "pb_map_blocks pb_server_stats pb_objects" ;;
    *) echo "unknown role '$1'" >&2; exit 2 ;;
  esac
}

rule() {  # rule publish|subscribe PARTITION TOPICS...
  kind=$1
  partition=$2
  shift 2
  [ $# -gt 0 ] || return 0
  echo "        <$kind><topics>"
  for topic in "$@"; do echo "          <topic>$topic</topic>"; done
  echo "        </topics><partitions><partition>$partition</partition></partitions></$kind>"
}

for pair in "$@"; do
  device=${pair%%:*}
  role=${pair#*:}
  topics "$role" publish > /dev/null
  case "$device" in
    '' | *[!A-Za-z0-9_.-]*)
      echo "device name '$device': use letters, digits, '_', '.' and '-' (it is a client id)" >&2
      exit 2
      ;;
  esac
  subject="/O=Paintbrush/OU=$role/CN=$device"
  openssl ecparam -name prime256v1 -genkey -noout -out "$out/$device.key"
  openssl req -new -key "$out/$device.key" -subj "$subject" -out "$out/$device.csr"
  openssl x509 -req -in "$out/$device.csr" -CA "$out/ca.pem" -CAkey "$out/ca.key" \
    -CAcreateserial -sha256 -days 730 -out "$out/$device.pem" 2> /dev/null
  rm -f "$out/$device.csr"
  # Permissions: the subject as the certificate spells it (RFC 4514, most significant last).
  # shellcheck disable=SC2046 # one argument per topic
  publish=$(rule publish '*' $(topics "$role" publish))
  # shellcheck disable=SC2046
  subscribe=$(rule subscribe '*' $(topics "$role" subscribe))
  # shellcheck disable=SC2046
  own=$(rule subscribe "*/client/$device" $(topics "$role" own))
  cat > "$out/$device.permissions.xml" <<PERM
<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="$device">
      <subject_name>CN=$device,OU=$role,O=Paintbrush</subject_name>
      <validity><not_before>2020-01-01T00:00:00</not_before><not_after>2099-01-01T00:00:00</not_after></validity>
      <allow_rule>
        <domains><id_range><min>0</min><max>230</max></id_range></domains>
$publish
$subscribe
$own
      </allow_rule>
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
PERM
  openssl smime -sign -text -in "$out/$device.permissions.xml" -out "$out/$device.permissions.p7s" \
    -signer "$out/ca.pem" -inkey "$out/ca.key"
  # The device's profile: the template with this folder and device filled in.
  sed -e "s|\${PAINTBRUSH_SECURITY_DIR}|$out|g" -e "s|\${PAINTBRUSH_DEVICE}|$device|g" \
    "$template" > "$out/$device.xml"
  echo "$device ($role): $out/$device.xml"
done
