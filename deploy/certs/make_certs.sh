#!/usr/bin/env bash
# Make a site CA and the certificates of a SafeGuard Fleet deployment (mutual TLS over Zenoh).
#
#   deploy/certs/make_certs.sh [-o DIR] [-n SERVER_NAME]... [-d DAYS] ROBOT_ID...
#
#   -o DIR          where to write (default ./certs); created mode 0750
#   -n SERVER_NAME  a DNS name or IP address robots use to reach the router (repeatable);
#                   localhost and 127.0.0.1 are always added, for the control center on the
#                   server itself
#   -d DAYS         validity of the leaf certificates (default 825); the CA gets 10 years
#   -f              re-issue router.pem, control_center.pem and plant.pem even if they exist
#
# Writes ca.pem + ca.key (the site CA: keep ca.key OFF the robots and the server, offline if
# you can), router.pem/.key (serverAuth + clientAuth, subjectAltName = the server names),
# control_center.pem/.key, plant.pem/.key (the plant's side: the BMS gateway and, in
# simulation, fleet.sim) and ROBOT_ID.pem/.key for each robot (clientAuth, CN and
# subjectAltName DNS = the id, so zenoh's access control can match `cert_common_names`;
# deploy/make_site.py writes those rules). Operators' tools get a certificate the same way
# as robots, under their own name.
# Keys are ECDSA P-256 in PKCS#8, which rustls (zenoh's TLS) reads. An existing ca.pem/ca.key
# in DIR is reused, and so are router.pem, control_center.pem and plant.pem unless -f is
# given, so robots can be added later (`make_certs.sh -o DIR g1_7`) without re-issuing anyone
# else's certificate.
set -euo pipefail

out=./certs
days=825
names=()
force=0
usage() { sed -n '2,12p' "$0" | sed 's/^# \{0,1\}//'; exit "${1:-2}"; }
while getopts "o:n:d:fh" opt; do
  case "$opt" in
    o) out=$OPTARG ;;
    n) names+=("$OPTARG") ;;
    d) days=$OPTARG ;;
    f) force=1 ;;
    h) usage 0 ;;
    *) usage ;;
  esac
done
shift $((OPTIND - 1))
command -v openssl >/dev/null || { echo "make_certs.sh: openssl not found" >&2; exit 1; }
for id in "$@"; do
  # Robot ids become key-expression chunks and file names: same rule as shared.messages.ID_PATTERN.
  [[ $id =~ ^[A-Za-z0-9_-]{1,48}$ ]] || { echo "make_certs.sh: bad robot id '$id'" >&2; exit 2; }
  [[ $id == router || $id == control_center || $id == plant || $id == ca ]] && { echo "make_certs.sh: '$id' is reserved" >&2; exit 2; }
done

umask 027
mkdir -p "$out"
cd "$out"

newkey() {  # newkey FILE: a P-256 key in PKCS#8 PEM
  openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1" 2>/dev/null
  chmod 0640 "$1"
}

if [[ ! -f ca.pem || ! -f ca.key ]]; then
  newkey ca.key
  openssl req -x509 -new -key ca.key -sha256 -days 3650 -subj "/O=SafeGuard Fleet/CN=SafeGuard site CA" \
    -addext "basicConstraints=critical,CA:TRUE,pathlen:0" \
    -addext "keyUsage=critical,keyCertSign,cRLSign" \
    -addext "subjectKeyIdentifier=hash" -out ca.pem
  echo "made ca.pem"
fi

issue() {  # issue NAME EXTENDED_KEY_USAGE SUBJECT_ALT_NAMES
  local name=$1 eku=$2 san=$3 ext
  newkey "$name.key"
  ext=$(mktemp)
  trap 'rm -f "$ext"' RETURN
  cat >"$ext" <<EOF
basicConstraints=critical,CA:FALSE
keyUsage=critical,digitalSignature
extendedKeyUsage=$eku
subjectAltName=$san
subjectKeyIdentifier=hash
authorityKeyIdentifier=keyid
EOF
  openssl req -new -key "$name.key" -subj "/O=SafeGuard Fleet/CN=$name" -out "$name.csr"
  openssl x509 -req -in "$name.csr" -CA ca.pem -CAkey ca.key -CAcreateserial -sha256 \
    -days "$days" -extfile "$ext" -out "$name.pem" 2>/dev/null
  rm -f "$name.csr"
  echo "made $name.pem ($san)"
}

san_list() {  # san_list NAME...: DNS:a,IP:1.2.3.4,...
  local item list=""
  for item in "$@"; do
    if [[ $item =~ ^[0-9.]+$ || $item == *:* ]]; then list+="IP:$item,"; else list+="DNS:$item,"; fi
  done
  echo "${list%,}"
}

# The router verifies clients and is verified by them: it needs both usages.
if [[ $force == 1 || ! -f router.pem ]]; then
  issue router "serverAuth,clientAuth" "$(san_list "${names[@]}" localhost 127.0.0.1)"
elif [[ ${#names[@]} -gt 0 ]]; then
  echo "make_certs.sh: router.pem exists, -n ignored; add -f to re-issue it" >&2
fi
for fixed in control_center plant; do
  if [[ $force == 1 || ! -f $fixed.pem ]]; then
    issue "$fixed" "clientAuth" "DNS:$fixed"
  fi
done
for id in "$@"; do
  issue "$id" "clientAuth" "DNS:$id"
done
rm -f ca.srl
