<?xml version="1.0" encoding="UTF-8" ?>
<!-- Endpoint QoS of every UniWM node, one profile per kind of channel. The nodes pick these
     profiles by name (components/common/participant.h); change a value here and restart the
     nodes, no rebuild. A profiles file given to a node that itself defines uniwm_control_writer
     replaces this file whole (define every profile below there).

     Every endpoint asserts liveliness automatically with a 1 s lease (offered = requested, so
     every pair stays compatible): a client learns within about a second that a server's process
     is gone. Writers block at most 10 s on a full reliable history.

     Reliable writers heartbeat every 100 ms while a sample is unacknowledged (bulk: 50 ms), not
     Fast DDS's default 3 s: a sample lost on the network is asked for again and resent at the
     next heartbeat, so each loss cost up to 3 s. Measured on the multi-host tests (docs/
     RELIABILITY.md, session 16): the same episodes took 4.4 s without loss, 7.4 s at 1 % and 43 s
     at 5 % before, 2.4 s, 2.5 s and 3.7 s after. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <!-- Control: requests, replies, views. Reliable, volatile, keep all. -->
    <data_writer profile_name="uniwm_control_writer">
      <topic><historyQos><kind>KEEP_ALL</kind></historyQos></topic>
      <qos>
        <reliability><kind>RELIABLE</kind><max_blocking_time><sec>10</sec></max_blocking_time></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <liveliness><kind>AUTOMATIC</kind><lease_duration><sec>1</sec></lease_duration>
          <announcement_period><sec>0</sec><nanosec>250000000</nanosec></announcement_period></liveliness>
      </qos>
      <times><heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod></times>
    </data_writer>
    <data_reader profile_name="uniwm_control_reader">
      <topic><historyQos><kind>KEEP_ALL</kind></historyQos></topic>
      <qos>
        <reliability><kind>RELIABLE</kind><max_blocking_time><sec>10</sec></max_blocking_time></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <liveliness><kind>AUTOMATIC</kind><lease_duration><sec>1</sec></lease_duration>
          <announcement_period><sec>0</sec><nanosec>250000000</nanosec></announcement_period></liveliness>
      </qos>
    </data_reader>

    <!-- Bulk: K/V blocks. Reliable, volatile, a preallocated bounded history of 32 chunks;
         frequent heartbeats so readers acknowledge soon and the history drains.
         Data-sharing (zero copy between processes on one host) is OFF: in Fast DDS 2.9.1 a
         writer locks each data-sharing reader's notification mutex (shared memory, not robust)
         on every delivery and heartbeat, and a reader SIGKILLed while holding it leaves it
         locked. The writer's process then waits for ever or, where boost's lock timeout is
         compiled in, aborts: "Interprocess mutex timeout when locking. Possible deadlock: owner
         died without unlocking?" (the planner, in Distributed.RepeatedRandomRestartsUnderLoad…;
         docs/RELIABILITY.md, session 18). Fixed upstream in 2.12 (eProsima/Fast-DDS#3759).
         K/V goes through the shared-memory transport instead, which survives a dead peer:
         a 1 MB round trip took 0.72 ms against 0.31 ms by data-sharing (bench/kv_transfer_bench,
         session 18). A deployment whose nodes are never killed may set AUTOMATIC in both
         profiles below for the zero copy. -->
    <data_writer profile_name="uniwm_bulk_writer">
      <topic>
        <historyQos><kind>KEEP_ALL</kind></historyQos>
        <resourceLimitsQos><max_samples>32</max_samples><max_instances>1</max_instances>
          <max_samples_per_instance>32</max_samples_per_instance><allocated_samples>4</allocated_samples></resourceLimitsQos>
      </topic>
      <qos>
        <reliability><kind>RELIABLE</kind><max_blocking_time><sec>10</sec></max_blocking_time></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <liveliness><kind>AUTOMATIC</kind><lease_duration><sec>1</sec></lease_duration>
          <announcement_period><sec>0</sec><nanosec>250000000</nanosec></announcement_period></liveliness>
        <data_sharing><kind>OFF</kind></data_sharing>
      </qos>
      <times><heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod></times>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_writer>
    <data_reader profile_name="uniwm_bulk_reader">
      <topic>
        <historyQos><kind>KEEP_ALL</kind></historyQos>
        <resourceLimitsQos><max_samples>64</max_samples><max_instances>1</max_instances>
          <max_samples_per_instance>64</max_samples_per_instance><allocated_samples>4</allocated_samples></resourceLimitsQos>
      </topic>
      <qos>
        <reliability><kind>RELIABLE</kind><max_blocking_time><sec>10</sec></max_blocking_time></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <liveliness><kind>AUTOMATIC</kind><lease_duration><sec>1</sec></lease_duration>
          <announcement_period><sec>0</sec><nanosec>250000000</nanosec></announcement_period></liveliness>
        <data_sharing><kind>OFF</kind></data_sharing>
      </qos>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_reader>
    <!-- The logger's K/V readers: best effort, so a slow recorder never holds the system back,
         and without data-sharing (see the bulk profiles above; session 17 saw a planner K/V
         writer stuck full after a logger's SIGKILL). -->
    <data_reader profile_name="uniwm_bulk_recorder_reader">
      <topic>
        <historyQos><kind>KEEP_ALL</kind></historyQos>
        <resourceLimitsQos><max_samples>64</max_samples><max_instances>1</max_instances>
          <max_samples_per_instance>64</max_samples_per_instance><allocated_samples>4</allocated_samples></resourceLimitsQos>
      </topic>
      <qos>
        <reliability><kind>BEST_EFFORT</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <liveliness><kind>AUTOMATIC</kind><lease_duration><sec>1</sec></lease_duration>
          <announcement_period><sec>0</sec><nanosec>250000000</nanosec></announcement_period></liveliness>
        <data_sharing><kind>OFF</kind></data_sharing>
      </qos>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_reader>

    <!-- State: the latest status for late joiners. Reliable, transient local, keep last 1. -->
    <data_writer profile_name="uniwm_state_writer">
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos></topic>
      <qos>
        <reliability><kind>RELIABLE</kind><max_blocking_time><sec>10</sec></max_blocking_time></reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
        <liveliness><kind>AUTOMATIC</kind><lease_duration><sec>1</sec></lease_duration>
          <announcement_period><sec>0</sec><nanosec>250000000</nanosec></announcement_period></liveliness>
      </qos>
      <times><heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod></times>
    </data_writer>
    <data_reader profile_name="uniwm_state_reader">
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos></topic>
      <qos>
        <reliability><kind>RELIABLE</kind><max_blocking_time><sec>10</sec></max_blocking_time></reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
        <liveliness><kind>AUTOMATIC</kind><lease_duration><sec>1</sec></lease_duration>
          <announcement_period><sec>0</sec><nanosec>250000000</nanosec></announcement_period></liveliness>
      </qos>
    </data_reader>

    <!-- Record: episode and trajectory records and poses. Reliable, transient local, keep the
         last 1000, so a logger or gateway that joins late still gets the episode so far. -->
    <data_writer profile_name="uniwm_record_writer">
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1000</depth></historyQos></topic>
      <qos>
        <reliability><kind>RELIABLE</kind><max_blocking_time><sec>10</sec></max_blocking_time></reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
        <liveliness><kind>AUTOMATIC</kind><lease_duration><sec>1</sec></lease_duration>
          <announcement_period><sec>0</sec><nanosec>250000000</nanosec></announcement_period></liveliness>
      </qos>
      <times><heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod></times>
    </data_writer>
    <data_reader profile_name="uniwm_record_reader">
      <topic><historyQos><kind>KEEP_LAST</kind><depth>1000</depth></historyQos></topic>
      <qos>
        <reliability><kind>RELIABLE</kind><max_blocking_time><sec>10</sec></max_blocking_time></reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
        <liveliness><kind>AUTOMATIC</kind><lease_duration><sec>1</sec></lease_duration>
          <announcement_period><sec>0</sec><nanosec>250000000</nanosec></announcement_period></liveliness>
      </qos>
    </data_reader>
  </profiles>
</dds>
