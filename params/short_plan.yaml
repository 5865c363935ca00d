# A short station plan with every stage, for the demo test and a quick look:
# the EF+PF rotations every 30°, and tumbles at three of the paper's test
# inclinations on the 12 balance positions (n - 0.5)·30°. Format as in
# params/paper_plan.yaml.
samples_per_station: 4
fit:
  - name: rotation about x
    inclinations_deg: {from: 0, to: 180, step: 30}
    toolfaces_deg: [90, 270]
  - name: rotation about y
    inclinations_deg: {from: 0, to: 180, step: 30}
    toolfaces_deg: [0, 180]
  - name: rotation about z
    inclinations_deg: [90]
    toolfaces_deg: {from: 0, to: 330, step: 30}
  - name: tumbles
    inclinations_deg: [3.006, 10.008, 30.006]
    toolfaces_deg: {from: 15, to: 345, step: 30}
test:
  - name: at the test inclinations
    inclinations_deg: [3.006, 10.008, 30.006]
    toolfaces_deg: {from: 5, to: 335, step: 30}
  - name: between them
    inclinations_deg: [7.002, 19.998]
    toolfaces_deg: {from: 25, to: 355, step: 30}
