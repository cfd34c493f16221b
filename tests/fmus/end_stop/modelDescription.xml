<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="end_stop"
  guid="{3c1f0b6e-52a4-4d8e-9f0a-6f2e1d7b9a41}"
  description="A mass on a line against a hard end stop: state, time and step events, termination requests (tests only)"
  generationTool="lqrl (tests/fmus/end_stop)"
  variableNamingConvention="flat"
  numberOfEventIndicators="1">

  <ModelExchange
    modelIdentifier="end_stop"
    needsExecutionTool="false"
    completedIntegratorStepNotNeeded="false"
    canGetAndSetFMUstate="true"
    canSerializeFMUstate="false"
    canNotUseMemoryManagementFunctions="false">
    <SourceFiles>
      <File name="end_stop.c"/>
    </SourceFiles>
  </ModelExchange>

  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>

  <DefaultExperiment startTime="0" stopTime="2" stepSize="0.01"/>

  <ModelVariables>
    <!-- 1 --> <ScalarVariable name="position" valueReference="0" causality="output" variability="continuous" initial="exact" description="Position of the mass (state); the end stop is at wall, the free side above it">
      <Real unit="m" start="0.5" nominal="1"/>
    </ScalarVariable>
    <!-- 2 --> <ScalarVariable name="velocity" valueReference="1" causality="output" variability="continuous" initial="exact" description="Velocity of the mass (state)">
      <Real unit="m/s" start="0" nominal="1"/>
    </ScalarVariable>
    <!-- 3 --> <ScalarVariable name="force" valueReference="2" causality="input" variability="continuous" description="Force on the mass, held by the importer">
      <Real unit="N" start="0"/>
    </ScalarVariable>
    <!-- 4 --> <ScalarVariable name="mass" valueReference="3" causality="parameter" variability="fixed" initial="exact" description="Mass (> 0)">
      <Real unit="kg" start="1"/>
    </ScalarVariable>
    <!-- 5 --> <ScalarVariable name="wall" valueReference="4" causality="parameter" variability="fixed" initial="exact" description="Position of the end stop">
      <Real unit="m" start="0"/>
    </ScalarVariable>
    <!-- 6 --> <ScalarVariable name="restitution" valueReference="5" causality="parameter" variability="fixed" initial="exact" description="Coefficient of restitution e in (0, 1]: velocity := -e velocity at an impact">
      <Real start="0.8"/>
    </ScalarVariable>
    <!-- 7 --> <ScalarVariable name="v_min" valueReference="6" causality="parameter" variability="fixed" initial="exact" description="Rebound speed (>= 0) below which the mass stays on the stop instead of bouncing">
      <Real unit="m/s" start="1e-3"/>
    </ScalarVariable>
    <!-- 8 --> <ScalarVariable name="t_switch" valueReference="7" causality="parameter" variability="fixed" initial="exact" description="Time of the time event from which f_switch acts (none if &lt;= 0)">
      <Real unit="s" start="0"/>
    </ScalarVariable>
    <!-- 9 --> <ScalarVariable name="f_switch" valueReference="8" causality="parameter" variability="fixed" initial="exact" description="Extra constant force from t_switch on">
      <Real unit="N" start="0"/>
    </ScalarVariable>
    <!-- 10 --> <ScalarVariable name="stop_time" valueReference="9" causality="parameter" variability="fixed" initial="exact" description="fmi2CompletedIntegratorStep requests termination from this time on (none if &lt;= 0)">
      <Real unit="s" start="0"/>
    </ScalarVariable>
    <!-- 11 --> <ScalarVariable name="fault_time" valueReference="10" causality="parameter" variability="fixed" initial="exact" description="Time from which the fault selected by 'fault' occurs (testing only)">
      <Real unit="s" start="0"/>
    </ScalarVariable>
    <!-- 12 --> <ScalarVariable name="der(position)" valueReference="11" causality="local" variability="continuous" description="Time derivative of the position">
      <Real unit="m/s" derivative="1"/>
    </ScalarVariable>
    <!-- 13 --> <ScalarVariable name="der(velocity)" valueReference="12" causality="local" variability="continuous" description="Time derivative of the velocity">
      <Real unit="m/s2" derivative="2"/>
    </ScalarVariable>
    <!-- 14 --> <ScalarVariable name="terminate_at" valueReference="13" causality="parameter" variability="fixed" initial="exact" description="fmi2NewDiscreteStates requests termination at this impact (none if &lt;= 0)">
      <Integer start="0"/>
    </ScalarVariable>
    <!-- 15 --> <ScalarVariable name="detection" valueReference="14" causality="parameter" variability="fixed" initial="exact" description="How an impact is found: 0 the event indicator (state event), 1 fmi2CompletedIntegratorStep (step event; the indicator is then constant 1)">
      <Integer start="0"/>
    </ScalarVariable>
    <!-- 16 --> <ScalarVariable name="fault" valueReference="15" causality="parameter" variability="fixed" initial="exact" description="Fault injection from fault_time on: 0 none, 1 fmi2GetDerivatives returns fmi2Error, 2 fmi2GetEventIndicators returns fmi2Error, 3 fmi2NewDiscreteStates returns fmi2Error">
      <Integer start="0"/>
    </ScalarVariable>
    <!-- 17 --> <ScalarVariable name="impacts" valueReference="16" causality="output" variability="discrete" initial="calculated" description="Impacts since initialisation">
      <Integer/>
    </ScalarVariable>
  </ModelVariables>

  <ModelStructure>
    <Outputs>
      <Unknown index="1"/>
      <Unknown index="2"/>
      <Unknown index="17"/>
    </Outputs>
    <Derivatives>
      <Unknown index="12"/>
      <Unknown index="13"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="12"/>
      <Unknown index="13"/>
      <Unknown index="17"/>
    </InitialUnknowns>
  </ModelStructure>

</fmiModelDescription>
