<?xml version='1.0' encoding='UTF-8'?>
<root>
 <tabbed_widget name="Main Window" parent="main_window">
 <Tab containers="1" tab_name="ehs desmo">
  <Container>
   <DockSplitter orientation="-" count="6" sizes="0.167;0.167;0.167;0.167;0.167;0.167">
    <DockArea name="reference vs angle [rad]">
     <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
      <range left="0" right="1" top="1" bottom="-1"/>
      <limitY/>
      <curve name="/ehs/controller_state/reference" color="#1f77b4"/>
      <curve name="/ehs/sensor_state/angle" color="#d62728"/>
      <curve name="/ehs/truth/x1" color="#2ca02c"/>
     </plot>
    </DockArea>
    <DockArea name="tracking error [rad]">
     <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
      <range left="0" right="1" top="1" bottom="-1"/>
      <limitY/>
      <curve name="/ehs/controller_state/tracking_error" color="#1f77b4"/>
     </plot>
    </DockArea>
    <DockArea name="command [V or rad/s]">
     <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
      <range left="0" right="1" top="1" bottom="-1"/>
      <limitY/>
      <curve name="/ehs/command/value" color="#1f77b4"/>
      <curve name="/ehs/controller_state/command_raw" color="#d62728"/>
     </plot>
    </DockArea>
    <DockArea name="chamber pressures [Pa]">
     <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
      <range left="0" right="1" top="1" bottom="-1"/>
      <limitY/>
      <curve name="/ehs/sensor_state/p1" color="#1f77b4"/>
      <curve name="/ehs/sensor_state/p2" color="#d62728"/>
     </plot>
    </DockArea>
    <DockArea name="d1: desmo vs truth">
     <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
      <range left="0" right="1" top="1" bottom="-1"/>
      <limitY/>
      <curve name="/ehs/estimate/desmo/d1" color="#1f77b4"/>
      <curve name="/ehs/truth/d1" color="#d62728"/>
     </plot>
    </DockArea>
    <DockArea name="d2: desmo vs truth">
     <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
      <range left="0" right="1" top="1" bottom="-1"/>
      <limitY/>
      <curve name="/ehs/estimate/desmo/d2" color="#1f77b4"/>
      <curve name="/ehs/truth/d2" color="#d62728"/>
     </plot>
    </DockArea>
   </DockSplitter>
  </Container>
 </Tab>
 <currentTabIndex index="0"/>
 </tabbed_widget>
 <use_relative_time_offset enabled="1"/>
 <Plugins>
 <plugin ID="ROS2 Topic Subscriber">
  <use_header_stamp value="true"/>
  <discard_large_arrays value="true"/>
  <max_array_size value="100"/>
  <selected_topics>
   <topic name="/diagnostics"/>
   <topic name="/ehs/actuator_status"/>
   <topic name="/ehs/command"/>
   <topic name="/ehs/controller_state"/>
   <topic name="/ehs/estimate/desmo"/>
   <topic name="/ehs/sensor_state"/>
   <topic name="/ehs/truth"/>
  </selected_topics>
 </plugin>
 </Plugins>
 <previouslyLoadedData/>
 <customMathEquations/>
 <snippets/>
</root>
