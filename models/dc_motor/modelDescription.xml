<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="dc_motor"
  guid="{7fe25409-b333-4c97-a037-a2dc9f5c516d}"
  description="DC motor of Busoniu et al. (AQTR 2010): voltage in, angle and velocity out; optional armature inductance"
  generationTool="lqrl (models/dc_motor)"
  variableNamingConvention="flat"
  numberOfEventIndicators="0">

  <ModelExchange
    modelIdentifier="dc_motor"
    needsExecutionTool="false"
    completedIntegratorStepNotNeeded="true"
    canGetAndSetFMUstate="true"
    canSerializeFMUstate="false"
    canNotUseMemoryManagementFunctions="false">
    <SourceFiles>
      <File name="dc_motor.c"/>
    </SourceFiles>
  </ModelExchange>

  <CoSimulation
    modelIdentifier="dc_motor"
    canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUstate="true"
    canSerializeFMUstate="false"
    canNotUseMemoryManagementFunctions="false">
    <SourceFiles>
      <File name="dc_motor.c"/>
    </SourceFiles>
  </CoSimulation>

  <UnitDefinitions>
    <Unit name="rad"><BaseUnit rad="1"/></Unit>
    <Unit name="rad/s"><BaseUnit s="-1" rad="1"/></Unit>
    <Unit name="A"><BaseUnit A="1"/></Unit>
    <Unit name="V"><BaseUnit kg="1" m="2" s="-3" A="-1"/></Unit>
    <Unit name="kg.m2"><BaseUnit kg="1" m="2"/></Unit>
    <Unit name="N.m.s/rad"><BaseUnit kg="1" m="2" s="-1" rad="-1"/></Unit>
    <Unit name="N.m/A"><BaseUnit kg="1" m="2" s="-2" A="-1"/></Unit>
    <Unit name="Ohm"><BaseUnit kg="1" m="2" s="-3" A="-2"/></Unit>
    <Unit name="H"><BaseUnit kg="1" m="2" s="-2" A="-2"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>

  <DefaultExperiment startTime="0" stopTime="1.5" stepSize="0.005"/>

  <ModelVariables>
    <!-- 1 --> <ScalarVariable name="angle" valueReference="0" causality="output" variability="continuous" initial="exact" description="Shaft angle (state; start value settable before initialisation)">
      <Real unit="rad" start="0"/>
    </ScalarVariable>
    <!-- 2 --> <ScalarVariable name="velocity" valueReference="1" causality="output" variability="continuous" initial="exact" description="Angular velocity (state; start value settable before initialisation)">
      <Real unit="rad/s" start="0"/>
    </ScalarVariable>
    <!-- 3 --> <ScalarVariable name="current" valueReference="2" causality="output" variability="continuous" initial="exact" description="Armature current: a state if use_inductance, else (u - K velocity) / R">
      <Real unit="A" start="0"/>
    </ScalarVariable>
    <!-- 4 --> <ScalarVariable name="u" valueReference="3" causality="input" variability="continuous" description="Armature voltage, held over each communication step">
      <Real unit="V" start="0"/>
    </ScalarVariable>
    <!-- 5 --> <ScalarVariable name="J" valueReference="4" causality="parameter" variability="fixed" initial="exact" description="Rotor inertia">
      <Real unit="kg.m2" start="3.24e-5"/>
    </ScalarVariable>
    <!-- 6 --> <ScalarVariable name="b" valueReference="5" causality="parameter" variability="fixed" initial="exact" description="Viscous friction">
      <Real unit="N.m.s/rad" start="3.0e-6"/>
    </ScalarVariable>
    <!-- 7 --> <ScalarVariable name="K" valueReference="6" causality="parameter" variability="fixed" initial="exact" description="Torque and back-EMF constant">
      <Real unit="N.m/A" start="53.6e-3"/>
    </ScalarVariable>
    <!-- 8 --> <ScalarVariable name="R" valueReference="7" causality="parameter" variability="fixed" initial="exact" description="Armature resistance">
      <Real unit="Ohm" start="9.50"/>
    </ScalarVariable>
    <!-- 9 --> <ScalarVariable name="L" valueReference="8" causality="parameter" variability="fixed" initial="exact" description="Armature inductance (used only if use_inductance)">
      <Real unit="H" start="0.84e-3"/>
    </ScalarVariable>
    <!-- 10 --> <ScalarVariable name="fault_time" valueReference="9" causality="parameter" variability="fixed" initial="exact" description="Time from which the fault selected by 'fault' occurs (testing only)">
      <Real unit="s" start="0"/>
    </ScalarVariable>
    <!-- 11 --> <ScalarVariable name="use_inductance" valueReference="10" causality="parameter" variability="fixed" initial="exact" description="Third-order model with the armature current as a state">
      <Boolean start="false"/>
    </ScalarVariable>
    <!-- 12 --> <ScalarVariable name="fault" valueReference="11" causality="parameter" variability="fixed" initial="exact" description="Fault injection for tests: 0 none, 1 fmi2DoStep returns fmi2Error, 2 outputs become NaN (from fault_time on)">
      <Integer start="0"/>
    </ScalarVariable>
    <!-- 13 --> <ScalarVariable name="der(angle)" valueReference="12" causality="local" variability="continuous" description="Time derivative of the angle (model exchange)">
      <Real unit="rad/s" derivative="1"/>
    </ScalarVariable>
    <!-- 14 --> <ScalarVariable name="der(velocity)" valueReference="13" causality="local" variability="continuous" description="Time derivative of the velocity (model exchange)">
      <Real derivative="2"/>
    </ScalarVariable>
    <!-- 15 --> <ScalarVariable name="der(current)" valueReference="14" causality="local" variability="continuous" description="Time derivative of the current (model exchange; 0 unless use_inductance)">
      <Real derivative="3"/>
    </ScalarVariable>
  </ModelVariables>

  <ModelStructure>
    <Outputs>
      <Unknown index="1"/>
      <Unknown index="2"/>
      <Unknown index="3"/>
    </Outputs>
    <Derivatives>
      <Unknown index="13"/>
      <Unknown index="14"/>
      <Unknown index="15"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="13"/>
      <Unknown index="14"/>
      <Unknown index="15"/>
    </InitialUnknowns>
  </ModelStructure>

</fmiModelDescription>
