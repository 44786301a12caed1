<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="BlockAngle" guid="{5e1f0a57-0000-4000-8000-b10c0b10c002}" numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="block"/>
  <CoSimulation modelIdentifier="block" canHandleVariableCommunicationStepSize="true"/>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="1e-5"/>
  <ModelVariables>
    <ScalarVariable name="fault" valueReference="2" causality="parameter" variability="fixed" initial="exact"><Integer start="0"/></ScalarVariable>
    <ScalarVariable name="fault_after" valueReference="8" causality="parameter" variability="fixed" initial="exact"><Integer start="1"/></ScalarVariable>
    <ScalarVariable name="i_od" valueReference="3" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="i_oq" valueReference="4" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="v_od" valueReference="5" causality="output" variability="continuous" initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="v_oq" valueReference="6" causality="output" variability="continuous" initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="omega" valueReference="7" causality="output" variability="continuous" initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="v_d" valueReference="10" causality="local" variability="continuous" initial="exact"><Real start="311"/></ScalarVariable>
    <ScalarVariable name="v_q" valueReference="11" causality="local" variability="continuous" initial="exact"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="der(v_d)" valueReference="12" causality="local" variability="continuous" initial="calculated"><Real derivative="8"/></ScalarVariable>
    <ScalarVariable name="der(v_q)" valueReference="13" causality="local" variability="continuous" initial="calculated"><Real derivative="9"/></ScalarVariable>
    <ScalarVariable name="delta" valueReference="14" causality="local" variability="continuous" initial="exact"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="der(delta)" valueReference="15" causality="local" variability="continuous" initial="calculated"><Real derivative="12"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="5" dependencies="8"/><Unknown index="6" dependencies="9"/><Unknown index="7" dependencies=""/></Outputs>
    <Derivatives><Unknown index="10"/><Unknown index="11"/><Unknown index="13"/></Derivatives>
    <InitialUnknowns><Unknown index="5"/><Unknown index="6"/><Unknown index="7"/><Unknown index="10"/><Unknown index="11"/><Unknown index="13"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
