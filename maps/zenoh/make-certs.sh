#!/usr/bin/env bash
# Makes the certificates of a fleet that talks over TLS (a build with `--features tls`):
#   maps/zenoh/make-certs.sh DIR [HOST] [ID...]
# DIR gets ca.pem and ca.key (the fleet's certificate authority: keep ca.key offline),
# router.pem and router.key for zenohd (valid for localhost, 127.0.0.1 and HOST),
# and ID.pem and ID.key for each robot id and for the fleet merger (default: r1 r2 r3 fleet).
# A certificate's common name is the id that maps/zenoh/tls-router.json5's access rules know.
# Needs openssl. Certificates last 825 days; an existing CA in DIR is reused.
set -euo pipefail
[ $# -ge 1 ] || { echo "usage: $0 DIR [HOST] [ID...]" >&2; exit 2; }
dir=$1
host=${2:-localhost}
shift $(( $# >= 2 ? 2 : 1 ))
ids=("$@")
[ ${#ids[@]} -gt 0 ] || ids=(r1 r2 r3 fleet)
mkdir -p "$dir"
cd "$dir"
if [ ! -f ca.pem ]; then
  openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -days 825 \
    -subj "/CN=stairway fleet CA" -keyout ca.key -out ca.pem 2>/dev/null
fi
issue() { # name common-name subjectAltName
  openssl req -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -subj "/CN=$2" \
    -keyout "$1.key" -out "$1.csr" 2>/dev/null
  printf 'subjectAltName=%s\nbasicConstraints=CA:FALSE\nkeyUsage=digitalSignature\nextendedKeyUsage=serverAuth,clientAuth\n' "$3" >"$1.ext"
  openssl x509 -req -in "$1.csr" -CA ca.pem -CAkey ca.key -CAcreateserial -days 825 \
    -extfile "$1.ext" -out "$1.pem" 2>/dev/null
  rm -f "$1.csr" "$1.ext"
  chmod 600 "$1.key"
}
issue router router "DNS:localhost,IP:127.0.0.1,DNS:$host"
for id in "${ids[@]}"; do
  issue "$id" "$id" "DNS:$id"
done
chmod 600 ca.key
echo "$dir: ca.pem, router.pem, ${ids[*]/%/.pem}"
