<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="3.0"
  modelName="dc_motor3"
  instantiationToken="{5b1f7c3e-2a4d-4e8b-9f61-0c9d3a7e2b15}"
  description="Two-state DC motor of Busoniu et al. (AQTR 2010), FMI 3.0 co-simulation (lqrl test FMU)"
  generationTool="lqrl (tests/fmus/dc_motor_fmi3)"
  variableNamingConvention="flat">

  <CoSimulation
    modelIdentifier="dc_motor3"
    canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUState="false"
    canSerializeFMUState="false"
    providesIntermediateUpdate="false"
    canReturnEarly="false"
    hasEventMode="false"/>

  <UnitDefinitions>
    <Unit name="rad"/>
    <Unit name="rad/s"/>
    <Unit name="V"/>
    <Unit name="kg.m2"/>
    <Unit name="N.m.s/rad"/>
    <Unit name="N.m/A"/>
    <Unit name="Ohm"/>
  </UnitDefinitions>

  <DefaultExperiment startTime="0" stopTime="1.5" stepSize="0.005"/>

  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" description="Simulation time"/>
    <Float64 name="angle" valueReference="1" causality="output" variability="continuous" initial="exact" start="0" unit="rad" description="Shaft angle (state)"/>
    <Float64 name="velocity" valueReference="2" causality="output" variability="continuous" initial="exact" start="0" unit="rad/s" description="Angular velocity (state)"/>
    <Float64 name="u" valueReference="3" causality="input" variability="continuous" start="0" unit="V" description="Armature voltage, held over each step"/>
    <Float64 name="J" valueReference="4" causality="parameter" variability="fixed" start="3.24e-5" unit="kg.m2" description="Rotor inertia"/>
    <Float64 name="b" valueReference="5" causality="parameter" variability="fixed" start="3.0e-6" unit="N.m.s/rad" description="Viscous friction"/>
    <Float64 name="K" valueReference="6" causality="parameter" variability="fixed" start="53.6e-3" unit="N.m/A" description="Torque and back-EMF constant"/>
    <Float64 name="R" valueReference="7" causality="parameter" variability="fixed" start="9.50" unit="Ohm" description="Armature resistance"/>
  </ModelVariables>

  <ModelStructure>
    <Output valueReference="1"/>
    <Output valueReference="2"/>
  </ModelStructure>

</fmiModelDescription>
