<?xml version="1.0" encoding="UTF-8" standalone="no"?>
<!-- Lets Protégé (and kbrec) resolve the kbrec ontologies' imports offline, from this folder. -->
<catalog prefer="public" xmlns="urn:oasis:names:tc:entity:xmlns:xml:catalog">
    <group id="kbrec" prefer="public" xml:base="">
        <uri id="kbrec core" name="https://w3id.org/kbrec/ontologies/core" uri="core.owl"/>
        <uri id="kbrec core (version)" name="https://w3id.org/kbrec/ontologies/2026-12-16/core" uri="core.owl"/>
        <uri id="kbrec office" name="https://w3id.org/kbrec/ontologies/office" uri="office.owl"/>
        <uri id="kbrec office (version)" name="https://w3id.org/kbrec/ontologies/2026-12-16/office" uri="office.owl"/>
        <uri id="kbrec home" name="https://w3id.org/kbrec/ontologies/home" uri="home.owl"/>
        <uri id="kbrec home (version)" name="https://w3id.org/kbrec/ontologies/2026-12-16/home" uri="home.owl"/>
        <uri id="kbrec tabletop" name="https://w3id.org/kbrec/ontologies/tabletop" uri="tabletop.owl"/>
        <uri id="kbrec tabletop (version)" name="https://w3id.org/kbrec/ontologies/2026-12-16/tabletop" uri="tabletop.owl"/>
    </group>
</catalog>
