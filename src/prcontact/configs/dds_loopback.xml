<?xml version="1.0" encoding="UTF-8"?>
<!-- Cyclone DDS for one machine: discovery and data on the loopback interface only,
     multicast off, this machine as the one peer (unicast discovery of the participants'
     ports, indices 0-19). A robot's network needs its own interface and peers. -->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <General>
      <Interfaces>
        <NetworkInterface address="127.0.0.1"/>
      </Interfaces>
      <AllowMulticast>false</AllowMulticast>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>19</MaxAutoParticipantIndex>
      <Peers>
        <Peer address="127.0.0.1"/>
      </Peers>
    </Discovery>
  </Domain>
</CycloneDDS>
