<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Cyclone DDS (0.10.x) profile with DDS Security: the loopback profile's transport settings plus
  Cyclone's authentication, access-control and cryptography plugins (docs/security.md). Not used as
  is: deploy/security/make_security.sh OUT writes OUT/<device>.xml with ${PAINTBRUSH_SECURITY_DIR}
  (the generated material) and ${PAINTBRUSH_DEVICE} (whose identity and permissions) filled in;
  used as is, Cyclone takes both from the environment. Pass it as transport.cyclonedds_config or
  CYCLONEDDS_URI. The plugins are Debian's (libddsc0debian); PAINTBRUSH_DDS_SECURITY_LIBDIR
  points elsewhere.
-->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <General>
      <Interfaces>
        <NetworkInterface name="lo" />
      </Interfaces>
      <!-- Unicast discovery via the peer list; without multicast every process needs its own
           participant index (ports), hence ParticipantIndex=auto below. -->
      <AllowMulticast>false</AllowMulticast>
      <!-- Near-64 kB datagrams: ~1.9 GB/s and ~0.8 ms round trip for 1 MB on loopback here. -->
      <MaxMessageSize>65500B</MaxMessageSize>
      <FragmentSize>65000B</FragmentSize>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <!-- Up to 61 processes per domain (the default, 9, is too few for the integration tests).
           Not higher: ports are 7400 + 250 * domain + 11 + 2 * index, and at domain 232 an index
           above 62 would exceed 65535. -->
      <MaxAutoParticipantIndex>60</MaxAutoParticipantIndex>
      <!-- As in cyclonedds-loopback.xml: empty unless PAINTBRUSH_DDS_TAG is set (the tests). -->
      <Tag>${PAINTBRUSH_DDS_TAG:-}</Tag>
      <Peers>
        <Peer address="127.0.0.1" />
      </Peers>
    </Discovery>
    <Internal>
      <!-- A 30 MB sample arrives as ~460 datagrams in one burst: a large receive buffer avoids
           drops and retransmits. The kernel caps it at net.core.rmem_max; "max" is a request,
           a smaller buffer is a warning, not an error. -->
      <SocketReceiveBufferSize max="8MB" />
      <SocketSendBufferSize max="4MB" />
      <!-- A writer deleted with data its readers have not acknowledged waits this long (default
           1 s): a client whose server vanished would linger a second on the way out. -->
      <WriterLingerDuration>100ms</WriterLingerDuration>
    </Internal>
    <Security>
      <Authentication>
        <Library path="${PAINTBRUSH_DDS_SECURITY_LIBDIR:-/usr/lib/x86_64-linux-gnu/libddsc0debian}/libdds_security_auth.so"
                 initFunction="init_authentication" finalizeFunction="finalize_authentication" />
        <IdentityCA>file:${PAINTBRUSH_SECURITY_DIR}/ca.pem</IdentityCA>
        <IdentityCertificate>file:${PAINTBRUSH_SECURITY_DIR}/${PAINTBRUSH_DEVICE}.pem</IdentityCertificate>
        <PrivateKey>file:${PAINTBRUSH_SECURITY_DIR}/${PAINTBRUSH_DEVICE}.key</PrivateKey>
      </Authentication>
      <AccessControl>
        <Library path="${PAINTBRUSH_DDS_SECURITY_LIBDIR:-/usr/lib/x86_64-linux-gnu/libddsc0debian}/libdds_security_ac.so"
                 initFunction="init_access_control" finalizeFunction="finalize_access_control" />
        <PermissionsCA>file:${PAINTBRUSH_SECURITY_DIR}/ca.pem</PermissionsCA>
        <Governance>file:${PAINTBRUSH_SECURITY_DIR}/governance.p7s</Governance>
        <Permissions>file:${PAINTBRUSH_SECURITY_DIR}/${PAINTBRUSH_DEVICE}.permissions.p7s</Permissions>
      </AccessControl>
      <Cryptographic>
        <Library path="${PAINTBRUSH_DDS_SECURITY_LIBDIR:-/usr/lib/x86_64-linux-gnu/libddsc0debian}/libdds_security_crypto.so"
                 initFunction="init_crypto" finalizeFunction="finalize_crypto" />
      </Cryptographic>
    </Security>
  </Domain>
</CycloneDDS>
