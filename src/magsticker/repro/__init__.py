"""The paper's reproductions behind commands: Table I and Figure 5, Figure 2 (the force
stand), Figure 3 (grasp widths). Each wires a simulated world to the library's public
estimators and writes its outputs where it is told."""
