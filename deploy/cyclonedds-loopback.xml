<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Cyclone DDS (0.10.x) profile for every Paintbrush process on one machine, over loopback only:
  tests, the demo, a server and its clients on one backpack. Nothing leaves 127.0.0.1.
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
      <!-- Participants discover only those with the same tag: empty unless PAINTBRUSH_DDS_TAG is
           set. The tests set one per build folder, so that two checkouts testing at once on the
           same domain ids stay apart. -->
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
  </Domain>
</CycloneDDS>
