"""A planner's question, answered twice: "bring a mug from the table with the most mugs".

A waiter robot has looked at four restaurant tables (synthetic ones, generated from the tabletop ontology). Each table
has its own world model; a StoreMirror keeps each one's anchors in the embedded store. The planner then asks the
same question in Python (kbrec.World) and in SPARQL (the store), and both must agree.

    .venv/bin/python examples/bring_a_mug.py
"""

from __future__ import annotations

from kbrec import World, load_domain
from kbrec.anchoring import Detections, train_crf, train_matcher
from kbrec.geometry import Camera
from kbrec.synth import SceneGenerator
from kbrec.writeback import StoreMirror, WorldStore, WriteContext

MOST_MUGS = """
PREFIX kbrec: <https://w3id.org/kbrec/ontologies/core#>
PREFIX rdfs: <http://www.w3.org/2000/01/rdf-schema#>
SELECT ?g (COUNT(?mug) AS ?mugs) WHERE {
  GRAPH ?g { ?mug a kbrec:Anchor , ?type ; kbrec:recognitionProbability ?p }
  ?type rdfs:subClassOf* ?cls .
  FILTER(?p >= 0.5)
} GROUP BY ?g ORDER BY DESC(?mugs) ?g"""

MUGS_IN = """
PREFIX kbrec: <https://w3id.org/kbrec/ontologies/core#>
SELECT ?mug ?x ?y ?z WHERE {
  GRAPH ?g { ?mug a ?cls ; kbrec:centroidX ?x ; kbrec:centroidY ?y ; kbrec:centroidZ ?z ;
             kbrec:recognitionProbability ?p }
  FILTER(?p >= 0.5)
}"""


def main(tables: int = 4, seed: int = 3) -> dict[str, object]:
    tabletop = load_domain("tabletop")
    crf = train_crf(tabletop, n_scenes=400, random_state=0)  # from the ontology alone, about ten seconds
    matcher = train_matcher(tabletop, n_scenes=40)
    store = WorldStore()  # WorldStore("world/") keeps it on disk
    store.add_ontology(tabletop)  # so that SPARQL can follow rdfs:subClassOf
    worlds: dict[str, World] = {}
    batch = SceneGenerator(tabletop, random_state=seed).sample(tables)
    for k in range(tables):
        name = f"table{k + 1}"
        world = worlds[name] = World(tabletop, crf, matcher=matcher)
        with StoreMirror(world, store, WriteContext(world="cafe", robot=name)):  # writes after every frame
            for t, side in enumerate((-0.7, 0.0, 0.7)):  # three views along one side of the table
                world.observe(Detections.from_scene(batch, k), Camera((1.4, side, 1.3), (0.0, 0.0, 0.75)), float(t))
        labels = batch.labels[batch.node_ptr[k]:batch.node_ptr[k + 1]]
        truth = int((labels == tabletop.class_names.index("Mug")).sum())
        mugs = len(world.objects("Mug", 0.5))
        print(f"{name}: {len(world)} objects recognised, {mugs} recognised as mugs ({truth} mugs in truth)")

    robot = (1.5, 0.0, 0.9)
    # Python: count the mugs per table, then the nearest mug on the winner.
    counts = {name: len(w.objects("Mug", min_probability=0.5)) for name, w in worlds.items()}
    best = max(counts, key=lambda name: (counts[name], -int(name[5:])))
    mug, distance = worlds[best].nearest("Mug", robot, min_probability=0.5)
    print(f"Python: {best} has the most mugs ({counts[best]}); fetch {mug.id}, {distance:.2f} m away "
          f"(p = {mug.probability:.2f})")

    # SPARQL: the same question over the store, classes bound as values (never pasted into the query).
    ranking = store.query(MOST_MUGS, cls="https://w3id.org/kbrec/ontologies/tabletop#Mug")
    graph = ranking[0]["g"]
    rows = store.query(MUGS_IN, g=graph, cls="https://w3id.org/kbrec/ontologies/tabletop#Mug")
    nearest = min(rows, key=lambda r: sum((r[c] - q) ** 2 for c, q in zip("xyz", robot)))
    table = graph.rsplit("/", 1)[1]  # the graph https://w3id.org/kbrec/world/cafe/graph/<table>
    print(f"SPARQL: {table} has the most mugs ({ranking[0]['mugs']}); fetch {nearest['mug'].rsplit('/', 1)[1]}")
    return {"python": (best, mug.id), "sparql": (table, nearest["mug"].rsplit("/", 1)[1])}


if __name__ == "__main__":
    main()
