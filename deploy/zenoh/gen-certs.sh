#!/usr/bin/env bash
# A throw-away test CA and certificates for the secure zenoh router (deploy/zenoh/*.secure.json5).
#
#   deploy/zenoh/gen-certs.sh DIR [CLIENT_NAME ...]
#
# Writes into DIR (created if missing):
#   ca.pem, ca.key           the test CA (10 years; clients trust ca.pem)
#   router.pem, router.key   the router's certificate, signed by the CA; its names (SAN) are
#                            localhost, router, 127.0.0.1 and ::1, plus whatever the
#                            ROUTER_SANS variable adds, e.g. ROUTER_SANS="DNS:hub.lan,IP:10.0.0.5"
#   <name>.pem, <name>.key   one client certificate per CLIENT_NAME (common name = the name),
#                            for mutual TLS (transport/link/tls/enable_mtls) and ACL subjects
#                            by cert_common_names; not needed with user/password alone
#
# An existing CA in DIR is reused (so more client certificates can be added later); the router
# and client certificates are always re-issued. For tests and closed networks only: a real
# deployment gets its certificates from its own CA.
set -euo pipefail

if [[ $# -lt 1 || "$1" == -h || "$1" == --help ]]; then
    sed -n '2,17p' "$0" | sed 's/^# \{0,1\}//'
    [[ $# -ge 1 ]] && exit 0 || exit 2
fi
command -v openssl >/dev/null || { echo "gen-certs.sh: openssl not found" >&2; exit 1; }

dir=$1
shift
mkdir -p "$dir"
cd "$dir"
umask 077  # private keys readable by their owner only
days=${CERT_DAYS:-3650}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

newkey() {  # EC P-256: small and fast; rustls (zenoh's TLS) reads PKCS#8 PEM
    openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1" 2>/dev/null
}

if [[ ! -f ca.pem || ! -f ca.key ]]; then
    newkey ca.key
    openssl req -x509 -new -key ca.key -sha256 -days "$days" -subj "/CN=MAPF test CA" \
        -addext "basicConstraints=critical,CA:TRUE" \
        -addext "keyUsage=critical,keyCertSign,cRLSign" \
        -addext "subjectKeyIdentifier=hash" -out ca.pem
    echo "gen-certs.sh: new CA $dir/ca.pem"
fi

# issue NAME CN EKU SAN: NAME.key + NAME.pem signed by the CA
issue() {
    local name=$1 cn=$2 eku=$3 san=$4
    newkey "$name.key"
    openssl req -new -key "$name.key" -subj "/CN=$cn" -out "$tmp/$name.csr"
    cat >"$tmp/$name.ext" <<EOF
basicConstraints=critical,CA:FALSE
keyUsage=critical,digitalSignature,keyEncipherment
extendedKeyUsage=$eku
subjectKeyIdentifier=hash
authorityKeyIdentifier=keyid
subjectAltName=$san
EOF
    openssl x509 -req -in "$tmp/$name.csr" -CA ca.pem -CAkey ca.key -CAcreateserial \
        -sha256 -days "$days" -extfile "$tmp/$name.ext" -out "$name.pem" 2>/dev/null
    echo "gen-certs.sh: $dir/$name.pem (CN=$cn, $san)"
}

router_san="DNS:localhost,DNS:router,IP:127.0.0.1,IP:::1"
[[ -n "${ROUTER_SANS:-}" ]] && router_san="$router_san,$ROUTER_SANS"
# serverAuth to accept clients; clientAuth too, so a router can also connect to a hub router.
issue router router serverAuth,clientAuth "$router_san"

for name in "$@"; do
    [[ "$name" =~ ^[A-Za-z0-9_.-]+$ ]] || { echo "gen-certs.sh: bad name $name" >&2; exit 2; }
    [[ "$name" == ca || "$name" == router ]] && { echo "gen-certs.sh: $name is taken" >&2; exit 2; }
    issue "$name" "$name" clientAuth "DNS:$name"
done
chmod 644 ./*.pem
rm -f ca.srl
