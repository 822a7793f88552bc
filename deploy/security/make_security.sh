#!/usr/bin/env bash
# DDS Security for the UniWM nodes (Fast DDS's builtin plugins: PKI-DH authentication,
# Access-Permissions, AES-GCM-GMAC encryption), made with openssl:
#   deploy/security/make_security.sh OUT_DIR [--base PROFILES.xml] [--domains MIN-MAX] [--days N]
# writes
#   OUT_DIR/identity_ca.pem, permissions_ca.pem (and their keys, mode 600)
#   OUT_DIR/governance.xml and governance.p7s (signed by the permissions CA): no unauthenticated
#     participant may join; discovery, liveliness, every topic's metadata and data encrypted;
#     read and write access control on every topic
#   OUT_DIR/<principal>/{cert.pem,key.pem,permissions.xml,permissions.p7s,profiles.xml} for each
#     principal: backbone, memory, tokenizer, planner, gateway, logger, client, replay, intruder
#     (intruder: a valid identity allowed to join and to read diagnostics only, for the tests)
# Each profiles.xml is BASE (default deploy/fastdds/one_host.xml) with the principal's security
# properties added to its participant profile: start a node with --profiles OUT_DIR/<name>/profiles.xml.
# Least privilege: each principal may publish and subscribe only the topics its node uses
# (the tokenizer, for one, cannot publish on the memory topics; a client can only call the gateway).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
out="${1:-}"
[ -n "$out" ] || { echo "usage: make_security.sh OUT_DIR [--base PROFILES.xml] [--domains MIN-MAX] [--days N]" >&2; exit 2; }
shift
base="$root/deploy/fastdds/one_host.xml"
domains="0-232"
days=3650
while [ $# -gt 0 ]; do
  case "$1" in
    --base) base="$2"; shift 2 ;;
    --domains) domains="$2"; shift 2 ;;
    --days) days="$2"; shift 2 ;;
    *) echo "make_security.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
[ -f "$base" ] || { echo "make_security.sh: no profiles file $base" >&2; exit 2; }
[[ "$domains" =~ ^([0-9]+)-([0-9]+)$ ]] || { echo "make_security.sh: --domains must be MIN-MAX, not $domains" >&2; exit 2; }
dmin="${BASH_REMATCH[1]}" dmax="${BASH_REMATCH[2]}"
grep -q '<participant profile_name="uniwm_participant"' "$base" || { echo "make_security.sh: $base has no participant profile uniwm_participant" >&2; exit 2; }

mkdir -p "$out"
out="$(cd "$out" && pwd)"
umask 077

# Service topics: a server reads requests and writes replies, a client the other way round.
serves() { echo "pub:rr/uniwm/$1Reply pub:rr/uniwm/$1Kv sub:rq/uniwm/$1Request sub:rq/uniwm/$1Kv"; }
calls() { echo "pub:rq/uniwm/$1Request pub:rq/uniwm/$1Kv sub:rr/uniwm/$1Reply sub:rr/uniwm/$1Kv"; }
declare -A grants=(
  [backbone]="$(serves backbone)"
  [memory]="$(serves memory)"
  [tokenizer]="$(serves tokenizer)"
  [planner]="$(serves planner) $(calls backbone) $(calls memory) $(calls tokenizer) pub:uniwm/episode pub:uniwm/trajectory pub:rt/uniwm/pose pub:rt/uniwm/imagined_view"
  [gateway]="$(serves navigate) $(calls planner) pub:uniwm/diagnostics sub:uniwm/episode sub:uniwm/trajectory"
  [logger]="sub:*"
  [client]="$(calls navigate)"
  [replay]="pub:*"
  [intruder]="sub:uniwm/diagnostics"
)

make_ca() {
  local name="$1"
  openssl ecparam -name prime256v1 -genkey -noout -out "$out/${name}_key.pem"
  openssl req -new -x509 -sha256 -days "$days" -key "$out/${name}_key.pem" -out "$out/$name.pem" -subj "/O=UniWM/CN=UniWM $name"
}

topics_xml() {  # "pub" or "sub", then the grant's entries
  local kind="$1"; shift
  local any=0
  for entry in "$@"; do
    [ "${entry%%:*}" = "$kind" ] || continue
    [ $any = 0 ] && printf '          <%s><topics>\n' "$([ "$kind" = pub ] && echo publish || echo subscribe)"
    any=1
    printf '            <topic>%s</topic>\n' "${entry#*:}"
  done
  [ $any = 1 ] && printf '          </topics></%s>\n' "$([ "$kind" = pub ] && echo publish || echo subscribe)"
  return 0
}

sign() { openssl smime -sign -in "$1" -text -out "$2" -signer "$out/permissions_ca.pem" -inkey "$out/permissions_ca_key.pem"; }

make_ca identity_ca
make_ca permissions_ca

cat > "$out/governance.xml" <<EOF
<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-Security/20170801/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains><id_range><min>$dmin</min><max>$dmax</max></id_range></domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>NONE</rtps_protection_kind>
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
EOF
sign "$out/governance.xml" "$out/governance.p7s"

not_before="$(date -u +%Y-%m-%dT%H:%M:%S -d '-1 day')"
not_after="$(date -u +%Y-%m-%dT%H:%M:%S -d "+$days days")"
for name in "${!grants[@]}"; do
  dir="$out/$name"
  mkdir -p "$dir"
  subject="/O=UniWM/CN=uniwm-$name"
  openssl ecparam -name prime256v1 -genkey -noout -out "$dir/key.pem"
  openssl req -new -sha256 -key "$dir/key.pem" -subj "$subject" -out "$dir/cert.csr"
  openssl x509 -req -sha256 -days "$days" -in "$dir/cert.csr" -CA "$out/identity_ca.pem" -CAkey "$out/identity_ca_key.pem" \
    -CAcreateserial -out "$dir/cert.pem" 2> /dev/null
  rm -f "$dir/cert.csr"
  # shellcheck disable=SC2086
  read -r -a entries <<< "${grants[$name]}"
  {
    cat <<EOF
<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-Security/20170801/omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="uniwm-$name">
      <subject_name>CN=uniwm-$name,O=UniWM</subject_name>
      <validity><not_before>$not_before</not_before><not_after>$not_after</not_after></validity>
      <allow_rule>
        <domains><id_range><min>$dmin</min><max>$dmax</max></id_range></domains>
EOF
    topics_xml pub "${entries[@]}"
    topics_xml sub "${entries[@]}"
    cat <<EOF
      </allow_rule>
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
EOF
  } > "$dir/permissions.xml"
  sign "$dir/permissions.xml" "$dir/permissions.p7s"
  # The base profiles with this principal's security properties in its participant profile.
  props="        <propertiesPolicy><properties>"
  add() { props+="<property><name>$1</name><value>$2</value></property>"; }
  add dds.sec.auth.plugin builtin.PKI-DH
  add dds.sec.auth.builtin.PKI-DH.identity_ca "file://$out/identity_ca.pem"
  add dds.sec.auth.builtin.PKI-DH.identity_certificate "file://$dir/cert.pem"
  add dds.sec.auth.builtin.PKI-DH.private_key "file://$dir/key.pem"
  add dds.sec.access.plugin builtin.Access-Permissions
  add dds.sec.access.builtin.Access-Permissions.permissions_ca "file://$out/permissions_ca.pem"
  add dds.sec.access.builtin.Access-Permissions.governance "file://$out/governance.p7s"
  add dds.sec.access.builtin.Access-Permissions.permissions "file://$dir/permissions.p7s"
  add dds.sec.crypto.plugin builtin.AES-GCM-GMAC
  props+="</properties></propertiesPolicy>"
  # After the participant profile's <rtps> opening tag.
  awk -v props="$props" '
    /<participant profile_name="uniwm_participant"/ { inside = 1 }
    { print }
    inside && /<rtps>/ { print props; inside = 0 }
  ' "$base" > "$dir/profiles.xml"
done
rm -f "$out"/*.srl
echo "make_security.sh: CAs, governance and ${#grants[@]} identities in $out"
